// BuildGrid (voxel_grid.h): the input's finite, in-range points binned
// into voxels and each voxel's centroid and weight.

#include "voxel_grid.h"

#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>
#include <numeric>
#include <vector>

#include "segmentation_internal.h"

namespace mugshot {
namespace internal {
namespace {

Eigen::Vector3i CellOf(const Point& p, float inv_leaf) {
  return {static_cast<int>(std::floor(p.x * inv_leaf)),
          static_cast<int>(std::floor(p.y * inv_leaf)),
          static_cast<int>(std::floor(p.z * inv_leaf))};
}

}  // namespace

void BuildGrid(const Cloud& scene, float max_range, float leaf, Grid* grid) {
  grid->leaf = leaf;
  const float max_range_sq = max_range * max_range;
  grid->point_index.reserve(scene.size());
  for (size_t i = 0; i < scene.size(); ++i) {
    const Point& p = scene[i];
    if (!IsFinite(p)) continue;
    if (p.x * p.x + p.y * p.y + p.z * p.z > max_range_sq) continue;
    grid->point_index.push_back(static_cast<int>(i));
  }
  const size_t n = grid->point_index.size();
  auto& centroids = grid->centroids->points;
  if (leaf <= 0.0f) {
    grid->voxel_of.resize(n);
    std::iota(grid->voxel_of.begin(), grid->voxel_of.end(), 0);
    grid->weight.assign(n, 1);
    centroids.resize(n);
    for (size_t k = 0; k < n; ++k) {
      const Point& p = scene[grid->point_index[k]];
      centroids[k] = pcl::PointXYZ(p.x, p.y, p.z);
    }
  } else {
    const float inv_leaf = 1.0f / leaf;
    grid->table = std::make_unique<VoxelTable>(n / 4 + 16);
    grid->voxel_of.resize(n);
    // Float sums: a voxel holds at most a few hundred points of similar
    // coordinates, far from float's precision limit.
    std::vector<Eigen::Vector3f> sums;
    sums.reserve(n / 2 + 16);
    grid->weight.reserve(n / 2 + 16);
    grid->cell.reserve(n / 2 + 16);
    // Neighbouring pixels of an organized frame mostly share a voxel: the
    // previous point's voxel is reused without a hash lookup.
    Eigen::Vector3i last_cell(std::numeric_limits<int>::min(), 0, 0);
    int last_id = -1;
    for (size_t k = 0; k < n; ++k) {
      const Point& p = scene[grid->point_index[k]];
      const Eigen::Vector3i c = CellOf(p, inv_leaf);
      bool inserted = false;
      int id = last_id;
      if (c != last_cell) {
        id =
            grid->table->FindOrInsert(PackKey(c.x(), c.y(), c.z()),
                                      static_cast<int>(sums.size()), &inserted);
        last_cell = c;
        last_id = id;
      }
      if (inserted) {
        sums.emplace_back(Eigen::Vector3f::Zero());
        grid->weight.push_back(0);
        grid->cell.push_back(c);
      }
      sums[id] += p.getVector3fMap();
      ++grid->weight[id];
      grid->voxel_of[k] = id;
    }
    centroids.resize(sums.size());
    for (size_t v = 0; v < sums.size(); ++v) {
      const Eigen::Vector3f c = sums[v] / static_cast<float>(grid->weight[v]);
      centroids[v] = pcl::PointXYZ(c.x(), c.y(), c.z());
    }
  }
  grid->centroids->width = static_cast<uint32_t>(centroids.size());
  grid->centroids->height = 1;
  grid->centroids->is_dense = true;
}

}  // namespace internal
}  // namespace mugshot
