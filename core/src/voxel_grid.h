// The voxel grid of the voxel path (segment_voxels.cc): the open-addressing
// table from a packed cell key to a voxel id, the grid of an input cloud's
// finite, in-range points, and the bucketed fixed-radius neighbour index
// that both paths' Euclidean clustering uses. Private to mugshot_core.
//
// Contract: every type here is owned by one call and not thread-safe to
// mutate; const queries may run concurrently. Lengths in metres.
#pragma once

#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include <Eigen/Core>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <memory>
#include <utility>
#include <vector>

#include "mugshot/core/cloud.h"

namespace mugshot {
namespace internal {

// Open-addressing hash from a packed voxel key to a voxel id.
// std::unordered_map costs ~3x more on 300k inserts; this table is private to
// one call.
class VoxelTable {
 public:
  explicit VoxelTable(size_t expected) {
    size_t cap = 16;
    while (cap < expected * 2) cap <<= 1;
    keys_.assign(cap, kEmpty);
    values_.assign(cap, -1);
    mask_ = cap - 1;
  }

  // Returns the id stored for key, inserting next_id if the key is new.
  int FindOrInsert(uint64_t key, int next_id, bool* inserted) {
    if ((size_ + 1) * 10 > keys_.size() * 7) Grow();
    size_t slot = Hash(key) & mask_;
    while (true) {
      if (keys_[slot] == key) {
        *inserted = false;
        return values_[slot];
      }
      if (keys_[slot] == kEmpty) {
        keys_[slot] = key;
        values_[slot] = next_id;
        ++size_;
        *inserted = true;
        return next_id;
      }
      slot = (slot + 1) & mask_;
    }
  }

  // The id stored for key, -1 if there is none.
  int Find(uint64_t key) const {
    size_t slot = Hash(key) & mask_;
    while (true) {
      if (keys_[slot] == key) return values_[slot];
      if (keys_[slot] == kEmpty) return -1;
      slot = (slot + 1) & mask_;
    }
  }

 private:
  void Grow() {
    std::vector<uint64_t> old_keys = std::move(keys_);
    std::vector<int> old_values = std::move(values_);
    keys_.assign(old_keys.size() * 2, kEmpty);
    values_.assign(old_keys.size() * 2, -1);
    mask_ = keys_.size() - 1;
    for (size_t i = 0; i < old_keys.size(); ++i) {
      if (old_keys[i] == kEmpty) continue;
      size_t slot = Hash(old_keys[i]) & mask_;
      while (keys_[slot] != kEmpty) slot = (slot + 1) & mask_;
      keys_[slot] = old_keys[i];
      values_[slot] = old_values[i];
    }
  }

  static constexpr uint64_t kEmpty = std::numeric_limits<uint64_t>::max();
  static size_t Hash(uint64_t k) {
    k ^= k >> 33;
    k *= 0xff51afd7ed558ccdULL;
    k ^= k >> 33;
    return static_cast<size_t>(k);
  }
  std::vector<uint64_t> keys_;
  std::vector<int> values_;
  size_t mask_ = 0;
  size_t size_ = 0;
};

// 21 bits per axis: +-2^20 voxels, i.e. +-5 km at 5 mm, far beyond any range.
constexpr int64_t kKeyBias = 1 << 20;
inline uint64_t PackKey(int64_t ix, int64_t iy, int64_t iz) {
  return (static_cast<uint64_t>(ix + kKeyBias) << 42) |
         (static_cast<uint64_t>(iy + kKeyBias) << 21) |
         static_cast<uint64_t>(iz + kKeyBias);
}

// The finite, in-range input points and their voxels (BuildGrid). With leaf
// 0 every point is its own voxel.
struct Grid {
  float leaf = 0.0f;  // voxel side in metres (0: one voxel per point)
  std::vector<int> point_index;  // full-res input index of each valid point
  std::vector<int> voxel_of;     // voxel id of each valid point
  // Centroid of each voxel (its points' mean), indexed by voxel id.
  pcl::PointCloud<pcl::PointXYZ>::Ptr centroids{
      new pcl::PointCloud<pcl::PointXYZ>};
  std::vector<int> weight;            // full-res points per voxel
  std::vector<Eigen::Vector3i> cell;  // integer coordinates (leaf > 0 only)
  std::unique_ptr<VoxelTable> table;  // cell -> voxel id (leaf > 0 only)
};

// Fills `grid` (which must be empty) with the points of `scene` that are
// finite and within max_range of the sensor, binned into voxels of side
// `leaf` (0: one voxel per point). Voxel ids follow the order in which the
// points first reach them.
void BuildGrid(const Cloud& scene, float max_range, float leaf, Grid* grid);

// Points bucketed into cubes of side `cell` for fixed-radius neighbour
// queries. Euclidean clustering with it visits ~27 small buckets per point,
// several times cheaper than kd-tree radius searches on these sizes. Holds
// a reference to pts, which must outlive it.
class CellIndex {
 public:
  CellIndex(const std::vector<Eigen::Vector3f>& pts, float cell)
      : pts_(pts), inv_cell_(1.0f / cell), table_(pts.size() + 16) {
    std::vector<int> bucket(pts.size());
    for (size_t i = 0; i < pts.size(); ++i) {
      bool inserted = false;
      bucket[i] = table_.FindOrInsert(
          Key(pts[i]), static_cast<int>(start_.size()), &inserted);
      if (inserted) start_.push_back(0);
      ++start_[bucket[i]];
    }
    // Counts -> start offsets, then fill.
    int sum = 0;
    for (int& s : start_) {
      const int count = s;
      s = sum;
      sum += count;
    }
    start_.push_back(sum);
    order_.resize(pts.size());
    std::vector<int> fill(start_.begin(), start_.end() - 1);
    for (size_t i = 0; i < pts.size(); ++i) {
      order_[fill[bucket[i]]++] = static_cast<int>(i);
    }
  }

  // Calls f(j, squared distance) for every point j within r of q.
  template <typename F>
  void ForEachWithin(const Eigen::Vector3f& q, float r, F&& f) const {
    const Eigen::Vector3i lo = Cell(q - Eigen::Vector3f::Constant(r));
    const Eigen::Vector3i hi = Cell(q + Eigen::Vector3f::Constant(r));
    const float r_sq = r * r;
    for (int x = lo.x(); x <= hi.x(); ++x) {
      for (int y = lo.y(); y <= hi.y(); ++y) {
        for (int z = lo.z(); z <= hi.z(); ++z) {
          const int b = table_.Find(PackKey(x, y, z));
          if (b < 0) continue;
          for (int k = start_[b]; k < start_[b + 1]; ++k) {
            const int j = order_[k];
            const float d = (pts_[j] - q).squaredNorm();
            if (d <= r_sq) f(j, d);
          }
        }
      }
    }
  }

 private:
  Eigen::Vector3i Cell(const Eigen::Vector3f& p) const {
    return {static_cast<int>(std::floor(p.x() * inv_cell_)),
            static_cast<int>(std::floor(p.y() * inv_cell_)),
            static_cast<int>(std::floor(p.z() * inv_cell_))};
  }
  uint64_t Key(const Eigen::Vector3f& p) const {
    const Eigen::Vector3i c = Cell(p);
    return PackKey(c.x(), c.y(), c.z());
  }

  const std::vector<Eigen::Vector3f>& pts_;
  float inv_cell_;
  VoxelTable table_;
  std::vector<int> start_;
  std::vector<int> order_;
};

}  // namespace internal
}  // namespace mugshot
