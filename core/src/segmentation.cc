// Scene segmentation: supporting plane by RANSAC over a voxel grid, objects
// by Euclidean clustering of the voxels above the plane, mapped back to the
// full-resolution input.
//
// Why the work happens on voxels: a VGA frame has ~300k points, a 5 mm grid
// leaves ~10-70k, which makes RANSAC and clustering cheap, and it evens out
// the 1/r^2 density of a depth sensor so near clutter does not dominate the
// plane fit. Sizes and the final clusters are always counted and returned at
// full resolution.

#include "mugshot/core/segmentation.h"

#include <pcl/sample_consensus/ransac.h>
#include <pcl/sample_consensus/sac_model_plane.h>

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <exception>
#include <limits>
#include <memory>
#include <numeric>
#include <random>
#include <string>
#include <unordered_map>
#include <utility>
#include <vector>

#include "cancel.h"
#include "parallel.h"
#include "planar.h"
#include "crease_split.h"
#include "occlusion_join.h"
#include "scene_refine.h"
#include "union_find.h"

namespace mugshot {
namespace {

// How many planes are fitted (extract, remove inliers, repeat) before the
// best supporting plane is chosen. Tables usually come first or second, after
// a floor or wall at most; more candidates cost time without changing picks.
constexpr int kMaxPlaneCandidates = 4;
// Wall test (see SegmentSceneImpl): a candidate at most this |cos| to the
// chosen plane whose inliers span this much height, or reach this far below
// the chosen plane, is a wall, not an object face.
constexpr float kWallMaxCos = 0.5f;
// Top-surface rule (ChooseCandidate): planes this parallel, this far apart.
constexpr float kParallelCos = 0.95f;
constexpr float kTopSurfaceMarginM = 0.05f;
constexpr float kWallMinSpanM = 0.40f;
constexpr float kWallBelowTopM = 0.03f;
// A later plane must hold at least this share of the first one's points to be
// a candidate; smaller ones are box faces and clutter.
constexpr float kMinCandidateShare = 0.1f;
// RANSAC hypotheses are scored on at most this many voxels (see
// FitCandidates).
constexpr size_t kRansacSampleVoxels = 4000;
// A cluster "stands on" a plane if its lowest point is within this much of
// the lowest allowed object height: objects touch their support. A cluster
// that does not ("floating") is usually a piece of an object cut off by a
// depth shadow (a bottle's handle, a bowl's outer wall behind its rim).
constexpr float kContactSlackM = 0.015f;
// Noise-adaptive object cut (organized path): residuals within kNoiseBandM
// of the plane, every kNoiseStride-th pixel (~24k of a VGA frame), cut at
// kNoiseCutSigmas sigma (a Gaussian tail beyond 3.5 sigma is 2.3e-4 of the
// table: isolated points far sparser than the clustering tolerance).
constexpr float kNoiseBandM = 0.04f;
constexpr int kNoiseStride = 13;
constexpr float kNoiseCutSigmas = 3.5f;
constexpr float kTolSigmas = 3.0f;
constexpr float kMaxNoiseToleranceM = 0.03f;
// Two clusters standing on the same footprint (convex hulls on the plane
// overlapping by half the smaller one) are one object.
constexpr float kFootprintMergeOverlap = 0.5f;
// A footprint overlap no two clusters reach: MergeFootprintOverlaps then
// merges only by its halves rule.
constexpr float kNeverFootprintMerge = 2.0f;

// The two halves of a mug seen from above (internal::HalvesRule): their
// footprints within one cluster tolerance.
internal::HalvesRule Halves(const SegmentationOptions& options) {
  internal::HalvesRule rule;
  rule.touch_gap_m = options.cluster_tolerance_m;
  return rule;
}
// A floating cluster joins the nearest other cluster within this many
// cluster tolerances: Kinect shadows around handles are ~2-2.5 cm wide, the
// gap between a bowl's inner and outer wall at its silhouette ~3.5 cm.
constexpr float kAttachTolerances = 2.5f;
// Clusters flatter than this share of their width and lower than
// kFlatMaxHeightM are residue of the support itself, e.g. a floor that bends
// by 2-4 cm in the corners of a Kinect frame at 2 m. (Genuinely flat things,
// paper, a plate, are dropped too; they are not what we recognise.)
constexpr float kFlatRatio = 0.1f;
constexpr float kFlatMaxHeightM = 0.05f;
// |cos| between plane normal and viewing ray below which a plane is seen
// nearly edge-on; its weight ramps down linearly to 0 at cos = 0, because
// edge-on fits are unreliable and are rarely what objects stand on.
constexpr float kFullFacingCos = 0.3f;

bool IsFinite(const Point& p) {
  return std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z);
}

// --- Voxel grid --------------------------------------------------------------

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
uint64_t PackKey(int64_t ix, int64_t iy, int64_t iz) {
  return (static_cast<uint64_t>(ix + kKeyBias) << 42) |
         (static_cast<uint64_t>(iy + kKeyBias) << 21) |
         static_cast<uint64_t>(iz + kKeyBias);
}

// The finite, in-range input points and their voxels. With leaf 0 every
// point is its own voxel.
struct Grid {
  float leaf = 0.0f;
  std::vector<int> point_index;  // full-res input index of each valid point
  std::vector<int> voxel_of;     // voxel id of each valid point
  pcl::PointCloud<pcl::PointXYZ>::Ptr centroids{
      new pcl::PointCloud<pcl::PointXYZ>};
  std::vector<int> weight;            // full-res points per voxel
  std::vector<Eigen::Vector3i> cell;  // integer coordinates (leaf > 0 only)
  std::unique_ptr<VoxelTable> table;  // cell -> voxel id (leaf > 0 only)
};

Eigen::Vector3i CellOf(const Point& p, float inv_leaf) {
  return {static_cast<int>(std::floor(p.x * inv_leaf)),
          static_cast<int>(std::floor(p.y * inv_leaf)),
          static_cast<int>(std::floor(p.z * inv_leaf))};
}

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

// Points bucketed into cubes of side `cell` for fixed-radius neighbour
// queries. Euclidean clustering with it visits ~27 small buckets per point,
// several times cheaper than kd-tree radius searches on these sizes.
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

// --- Plane extent ------------------------------------------------------------

// The plane's inliers projected into 2-D plane coordinates and their convex
// hull; "inside the extent" is the same test as PCL's
// ExtractPolygonalPrismData over a ConvexHull, without qhull's global state.
class PlaneFrame {
 public:
  explicit PlaneFrame(const Eigen::Vector4f& plane) : plane_(plane) {
    const Eigen::Vector3f n = plane.head<3>();
    Eigen::Vector3f axis = Eigen::Vector3f::UnitX();
    if (std::abs(n.x()) > 0.9f) axis = Eigen::Vector3f::UnitY();
    u_ = n.cross(axis).normalized();
    v_ = n.cross(u_);
  }

  float Height(const Eigen::Vector3f& p) const {
    return plane_.head<3>().dot(p) + plane_[3];
  }
  Eigen::Vector2f Project(const Eigen::Vector3f& p) const {
    return {u_.dot(p), v_.dot(p)};
  }

  void BuildHull(const std::vector<Eigen::Vector2f>& pts) {
    std::vector<Eigen::Vector2d> in;
    in.reserve(pts.size());
    for (const auto& p : pts) in.push_back(p.cast<double>());
    const std::vector<Eigen::Vector2d> h = internal::ConvexHull(std::move(in));
    hull_.clear();
    if (h.size() < 3) return;  // degenerate: nothing is inside
    for (const auto& p : h) hull_.push_back(p.cast<float>());
    lo_ = hi_ = hull_[0];
    for (const auto& p : hull_) {
      lo_ = lo_.cwiseMin(p);
      hi_ = hi_.cwiseMax(p);
    }
  }

  // Marks the cells of a `cell`-sized grid over the hull's box that lie
  // wholly inside the hull (all four corners inside: it is convex), so that
  // InsideRaster answers most queries with one look-up. At most max_cells.
  void BuildRaster(float cell, int max_cells) {
    raster_.clear();
    if (hull_.size() < 3) return;
    const Eigen::Vector2f size = hi_ - lo_;
    cell = std::max(
        cell, std::sqrt(size.x() * size.y() / static_cast<float>(max_cells)));
    if (!(cell > 0.0f)) return;
    inv_cell_ = 1.0f / cell;
    rw_ = static_cast<int>(size.x() * inv_cell_) + 1;
    rh_ = static_cast<int>(size.y() * inv_cell_) + 1;
    std::vector<char> corner(static_cast<size_t>(rw_ + 1) * (rh_ + 1));
    for (int y = 0; y <= rh_; ++y) {
      for (int x = 0; x <= rw_; ++x) {
        corner[static_cast<size_t>(y) * (rw_ + 1) + x] =
            InsideFast(lo_ + Eigen::Vector2f(x, y) * cell);
      }
    }
    raster_.assign(static_cast<size_t>(rw_) * rh_, 0);
    for (int y = 0; y < rh_; ++y) {
      for (int x = 0; x < rw_; ++x) {
        const size_t c = static_cast<size_t>(y) * (rw_ + 1) + x;
        raster_[static_cast<size_t>(y) * rw_ + x] =
            corner[c] && corner[c + 1] && corner[c + rw_ + 1] &&
            corner[c + rw_ + 2];
      }
    }
  }
  bool InsideRaster(const Eigen::Vector2f& q) const {
    if (!raster_.empty()) {
      const Eigen::Vector2f r = (q - lo_) * inv_cell_;
      if (r.x() >= 0 && r.y() >= 0 && r.x() < rw_ && r.y() < rh_ &&
          raster_[static_cast<size_t>(r.y()) * rw_ + static_cast<int>(r.x())]) {
        return true;
      }
    }
    return InsideFast(q);
  }

  // Same answer as Inside (up to float rounding on the boundary) in
  // O(log hull size): a box test, then a binary search for the fan triangle
  // from vertex 0 that holds q. For per-pixel tests on organized frames.
  bool InsideFast(const Eigen::Vector2f& q) const {
    const int n = static_cast<int>(hull_.size());
    if (n < 3) return false;
    if (q.x() < lo_.x() || q.y() < lo_.y() || q.x() > hi_.x() ||
        q.y() > hi_.y()) {
      return false;
    }
    if (Cross(hull_[0], hull_[1], q) < 0 ||
        Cross(hull_[0], hull_[n - 1], q) > 0) {
      return false;
    }
    int lo = 1, hi = n - 1;
    while (hi - lo > 1) {
      const int mid = (lo + hi) / 2;
      if (Cross(hull_[0], hull_[mid], q) >= 0) {
        lo = mid;
      } else {
        hi = mid;
      }
    }
    return Cross(hull_[lo], hull_[lo + 1], q) >= 0;
  }

  bool Inside(const Eigen::Vector2f& q) const {
    if (hull_.size() < 3) return false;
    for (size_t i = 0, j = hull_.size() - 1; i < hull_.size(); j = i++) {
      if (Cross(hull_[j], hull_[i], q) < 0) return false;
    }
    return true;
  }

 private:
  static float Cross(const Eigen::Vector2f& o, const Eigen::Vector2f& a,
                     const Eigen::Vector2f& b) {
    return (a.x() - o.x()) * (b.y() - o.y()) -
           (a.y() - o.y()) * (b.x() - o.x());
  }
  Eigen::Vector4f plane_;
  Eigen::Vector3f u_, v_;
  std::vector<Eigen::Vector2f> hull_;
  Eigen::Vector2f lo_ = Eigen::Vector2f::Zero(), hi_ = Eigen::Vector2f::Zero();
  std::vector<char> raster_;  // BuildRaster: cell wholly inside the hull
  float inv_cell_ = 0.0f;
  int rw_ = 0, rh_ = 0;
};

// --- Candidates --------------------------------------------------------------

// What stands on a candidate plane (see ChooseCandidate).
struct Support {
  long supported = 0;  // clusters reaching down to the plane
  long hosted = 0;     // every cluster above it and inside its extent

  // Counts a cluster of `weight` full-res points whose lowest point is
  // min_height above the plane; clusters outside the size limits are not
  // objects and count for nothing.
  void Add(long weight, float min_height, const SegmentationOptions& options) {
    if (weight < options.min_cluster_points ||
        weight > options.max_cluster_points) {
      return;
    }
    hosted += weight;
    if (min_height <= options.min_object_height_m + kContactSlackM) {
      supported += weight;
    }
  }
};

struct Candidate {
  Eigen::Vector4f plane;     // oriented, d >= 0
  std::vector<int> inliers;  // voxel ids
  long weight = 0;           // full-res points in the inlier voxels
  float facing = 0.0f;       // |cos| of normal vs. ray to the inlier centroid
  long supported = 0;        // full-res points of clusters standing on it
  long hosted = 0;           // ... of every cluster above it, standing or not
  std::unique_ptr<PlaneFrame> frame;  // hull: the largest patch
  // The chosen plane's extent, when patches near the largest one join it
  // (see SelectTablePatches); empty when none do.
  std::vector<Eigen::Vector2f> joined_extent;
};

// Whether candidate j is a wall next to the chosen table `best` (see the
// wall passes of both paths): roughly perpendicular to it, with inliers
// spanning kWallMinSpanM in height or reaching kWallBelowTopM below the
// table top. point_of(inlier) is that inlier's position.
template <typename PointOf>
bool IsWall(const std::vector<Candidate>& cands, size_t best, size_t j,
            PointOf point_of) {
  if (j == best) return false;
  const Candidate& table = cands[best];
  const float cos_normals =
      std::abs(cands[j].plane.head<3>().dot(table.plane.head<3>()));
  if (cos_normals > kWallMaxCos) return false;
  float lo = std::numeric_limits<float>::max();
  float hi = std::numeric_limits<float>::lowest();
  for (int c : cands[j].inliers) {
    const float h = table.frame->Height(point_of(c));
    lo = std::min(lo, h);
    hi = std::max(hi, h);
  }
  return !(hi - lo < kWallMinSpanM && lo > -kWallBelowTopM);
}

// Points of a plane's largest connected patch, and of the patches near it.
struct Patches {
  std::vector<Eigen::Vector2f> largest;
  std::vector<Eigen::Vector2f> joined;  // empty when nothing joins
};

// The tail of both LargestPatch versions: point i (of n, in patch[i], at
// plane coordinates point(i)) goes to `largest` when its patch is
// `heaviest`, and to `joined` when its patch is kept and more than one is.
template <typename PointFn>
Patches CollectPatches(std::size_t n, const std::vector<int>& patch,
                       const std::vector<char>& keep, std::size_t heaviest,
                       PointFn&& point) {
  Patches out;
  const bool joins =
      std::count(keep.begin(), keep.end(), static_cast<char>(1)) > 1;
  for (std::size_t i = 0; i < n; ++i) {
    const bool largest = static_cast<std::size_t>(patch[i]) == heaviest;
    const bool joined = joins && keep[patch[i]];
    if (!largest && !joined) continue;
    const Eigen::Vector2f q = point(i);
    if (largest) out.largest.push_back(q);
    if (joined) out.joined.push_back(q);
  }
  return out;
}

Eigen::Vector4f Orient(const Eigen::VectorXf& c) {
  Eigen::Vector4f plane(c[0], c[1], c[2], c[3]);
  const float norm = plane.head<3>().norm();
  if (norm > 0) plane /= norm;
  if (plane[3] < 0) plane = -plane;
  return plane;
}

// The plane's extent is the hull of its connected patches near its largest
// one, not of all its inliers: the infinite table plane also grazes far
// things at table height (a strip of the back wall, the tops of boxes across
// the room), and a hull reaching them would let a whole distant wall count
// as "on the table". Nor the largest patch alone: a row of objects from the
// image's bottom edge to the back (each hiding the table behind it) cuts the
// visible table in two, and the objects beyond the cut would fall outside.
// Patches of at least kTablePatchMinShare of the largest join when their
// hulls come within kTablePatchMaxGapM (internal::SelectTablePatches): an
// object's own footprint and shadow are narrower across than that. The
// joined extent is only the chosen plane's: which plane is the table is
// decided on the largest patches, else a floor that the table cuts into
// pieces would span the table and win as "supporting" everything on it.
// Connectivity is 8-neighbourhood on a kPatchCellM grid in plane coordinates.
constexpr float kPatchCellM = 0.03f;
constexpr double kTablePatchMinShare = 0.05;
constexpr double kTablePatchMaxGapM = 0.25;

// keep[i] for each patch (its points in plane coordinates, and the points
// it stands for; null weights = one per point).
std::vector<char> ChooseTablePatches(
    const std::vector<std::vector<Eigen::Vector2d>>& points,
    const std::vector<long>* weights = nullptr) {
  std::vector<long> w;
  if (weights) {
    w = *weights;
  } else {
    for (const auto& p : points) w.push_back(static_cast<long>(p.size()));
  }
  const long heaviest = w.empty() ? 0 : *std::max_element(w.begin(), w.end());
  std::vector<char> keep(points.size(), 0);
  // Hulls only of patches that can join: the rest are most of the patches
  // (noise specks) and none of the time. The usual single candidate needs
  // no hull at all.
  std::vector<size_t> candidates;
  for (size_t i = 0; i < points.size(); ++i) {
    if (static_cast<double>(w[i]) >= kTablePatchMinShare * heaviest) {
      candidates.push_back(i);
    }
  }
  if (candidates.size() == 1) {
    keep[candidates[0]] = 1;
    return keep;
  }
  std::vector<std::vector<Eigen::Vector2d>> hulls(points.size());
  for (size_t i : candidates) hulls[i] = internal::ConvexHull(points[i]);
  for (size_t i : internal::SelectTablePatches(hulls, w, kTablePatchMinShare,
                                               kTablePatchMaxGapM)) {
    keep[i] = 1;
  }
  return keep;
}
// weight[i]: full-resolution points that projected[i] stands for.
Patches LargestPatch(const std::vector<Eigen::Vector2f>& projected,
                     const std::vector<int>& weight_of) {
  if (projected.size() < 3) return {projected, {}};
  std::unordered_map<uint64_t, int> cell_id;
  std::vector<int> cell_of(projected.size());
  std::vector<std::pair<int64_t, int64_t>> cells;
  for (size_t i = 0; i < projected.size(); ++i) {
    const int64_t cx =
        static_cast<int64_t>(std::floor(projected[i].x() / kPatchCellM));
    const int64_t cy =
        static_cast<int64_t>(std::floor(projected[i].y() / kPatchCellM));
    const uint64_t key = (static_cast<uint64_t>(cx + (1 << 30)) << 32) |
                         static_cast<uint64_t>(cy + (1 << 30));
    auto it = cell_id.emplace(key, static_cast<int>(cells.size()));
    if (it.second) cells.emplace_back(cx, cy);
    cell_of[i] = it.first->second;
  }
  std::vector<int> parent(cells.size());
  for (size_t i = 0; i < parent.size(); ++i) parent[i] = static_cast<int>(i);
  auto find = [&](int i) { return internal::FindRoot(parent, i); };
  for (size_t i = 0; i < cells.size(); ++i) {
    for (int dx = -1; dx <= 1; ++dx) {
      for (int dy = -1; dy <= 1; ++dy) {
        const int64_t nx = cells[i].first + dx, ny = cells[i].second + dy;
        const uint64_t key = (static_cast<uint64_t>(nx + (1 << 30)) << 32) |
                             static_cast<uint64_t>(ny + (1 << 30));
        auto it = cell_id.find(key);
        if (it != cell_id.end()) {
          parent[find(static_cast<int>(i))] = find(it->second);
        }
      }
    }
  }
  std::vector<int> patch_of_root(cells.size(), -1);
  std::vector<std::vector<Eigen::Vector2d>> points;
  std::vector<long> weights;
  std::vector<int> patch(projected.size());
  for (size_t i = 0; i < projected.size(); ++i) {
    const int r = find(cell_of[i]);
    if (patch_of_root[r] < 0) {
      patch_of_root[r] = static_cast<int>(points.size());
      points.emplace_back();
      weights.push_back(0);
    }
    patch[i] = patch_of_root[r];
    points[patch[i]].push_back(projected[i].cast<double>());
    weights[patch[i]] += weight_of[i];
  }
  const std::vector<char> keep = ChooseTablePatches(points, &weights);
  const size_t heaviest = static_cast<size_t>(
      std::max_element(weights.begin(), weights.end()) - weights.begin());
  return CollectPatches(projected.size(), patch, keep, heaviest,
                        [&](size_t i) { return projected[i]; });
}

// Fits up to kMaxPlaneCandidates planes, each on what the previous ones left.
// RANSAC hypotheses are scored on an even subsample of at most
// kRansacSampleVoxels voxels (a plane of >= 10% of them is still found with
// near certainty); the winner's inliers and least-squares refinement then
// use every remaining voxel.
std::vector<Candidate> FitCandidates(const Grid& grid,
                                     const SegmentationOptions& options) {
  std::vector<Candidate> out;
  const size_t nvox = grid.centroids->size();
  pcl::IndicesPtr remaining(new pcl::Indices(nvox));
  std::iota(remaining->begin(), remaining->end(), 0);
  long remaining_weight = static_cast<long>(grid.point_index.size());
  std::vector<char> taken(nvox, 0);
  long first_weight = 0;
  for (int k = 0; k < kMaxPlaneCandidates && remaining->size() >= 3; ++k) {
    if (k > 0 && remaining_weight < kMinCandidateShare * first_weight) break;
    pcl::IndicesPtr sample(new pcl::Indices);
    const size_t stride = remaining->size() / kRansacSampleVoxels + 1;
    sample->reserve(remaining->size() / stride + 1);
    for (size_t i = 0; i < remaining->size(); i += stride) {
      sample->push_back((*remaining)[i]);
    }
    auto model =
        std::make_shared<pcl::SampleConsensusModelPlane<pcl::PointXYZ>>(
            grid.centroids, *sample, /*random=*/false);
    pcl::RandomSampleConsensus<pcl::PointXYZ> ransac(
        model, options.plane_distance_threshold_m);
    ransac.setMaxIterations(options.plane_max_iterations);
    // Serial: PCL's default (-1) runs an OpenMP team per call, which makes
    // the result depend on thread timing, oversubscribes the server's worker
    // pool, and trips ASan with a bad free inside libpcl_sample_consensus.
    ransac.setNumberOfThreads(0);
    if (!ransac.computeModel()) break;
    Eigen::VectorXf coarse;
    ransac.getModelCoefficients(coarse);
    if (coarse.size() != 4) break;
    model->setIndices(remaining);
    pcl::Indices inliers;
    model->selectWithinDistance(coarse, options.plane_distance_threshold_m,
                                inliers);
    if (inliers.size() < 3) break;
    Eigen::VectorXf refined;
    model->optimizeModelCoefficients(inliers, coarse, refined);
    if (refined.size() != 4 || !refined.allFinite()) refined = coarse;
    model->selectWithinDistance(refined, options.plane_distance_threshold_m,
                                inliers);
    if (inliers.size() < 3) break;

    Candidate cand;
    cand.plane = Orient(refined);
    if (!cand.plane.allFinite() || cand.plane.head<3>().norm() < 0.5f) break;
    Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
    for (int v : inliers) {
      cand.weight += grid.weight[v];
      centroid += grid.centroids->points[v].getVector3fMap().cast<double>() *
                  grid.weight[v];
    }
    if (k == 0) first_weight = cand.weight;
    if (cand.weight < options.min_cluster_points ||
        cand.weight < kMinCandidateShare * first_weight) {
      break;
    }
    centroid /= static_cast<double>(cand.weight);
    const Eigen::Vector3f ray = centroid.cast<float>().normalized();
    cand.facing = std::abs(ray.dot(cand.plane.head<3>()));
    if (!std::isfinite(cand.facing)) cand.facing = 0.0f;

    cand.frame = std::make_unique<PlaneFrame>(cand.plane);
    std::vector<Eigen::Vector2f> projected;
    std::vector<int> weights;
    projected.reserve(inliers.size());
    weights.reserve(inliers.size());
    for (int v : inliers) {
      projected.push_back(
          cand.frame->Project(grid.centroids->points[v].getVector3fMap()));
      weights.push_back(grid.weight[v]);
      taken[v] = 1;
    }
    Patches patches = LargestPatch(projected, weights);
    cand.frame->BuildHull(patches.largest);
    cand.joined_extent = std::move(patches.joined);
    remaining_weight -= cand.weight;
    cand.inliers = std::move(inliers);
    out.push_back(std::move(cand));

    pcl::IndicesPtr next(new pcl::Indices);
    next->reserve(remaining->size());
    for (int v : *remaining) {
      if (!taken[v]) next->push_back(v);
    }
    remaining = std::move(next);
  }
  return out;
}

// --- Clusters ----------------------------------------------------------------

bool AbovePlaneInside(const PlaneFrame& frame, const Eigen::Vector3f& p,
                      const SegmentationOptions& options, float* height) {
  const float h = frame.Height(p);
  *height = h;
  if (h < options.min_object_height_m || h > options.max_object_height_m) {
    return false;
  }
  return frame.Inside(frame.Project(p));
}

struct VoxelCluster {
  std::vector<int> voxels;
  long weight = 0;  // full-res points
  float min_height = std::numeric_limits<float>::infinity();
  float max_height = -std::numeric_limits<float>::infinity();
  Eigen::Vector2f lo = Eigen::Vector2f::Constant(
      std::numeric_limits<float>::infinity());  // plane-coordinate box
  Eigen::Vector2f hi = -lo;
};

using internal::FindRoot;

// Euclidean clusters of the voxels above `frame`'s plane and inside its hull,
// floating fragments attached to their neighbour and flat residue dropped.
// Voxels with excluded[v] set are left out (used when scoring candidates, so
// that e.g. a table top is not counted as an object standing on a wall).
std::vector<VoxelCluster> ClusterVoxels(const Grid& grid,
                                        const PlaneFrame& frame,
                                        const SegmentationOptions& options,
                                        const std::vector<char>* excluded) {
  const auto& centroids = grid.centroids->points;
  std::vector<int> selected;
  std::vector<float> heights;
  std::vector<Eigen::Vector3f> above;
  for (size_t v = 0; v < centroids.size(); ++v) {
    if (excluded != nullptr && (*excluded)[v]) continue;
    float h = 0;
    const Eigen::Vector3f p = centroids[v].getVector3fMap();
    if (!AbovePlaneInside(frame, p, options, &h)) continue;
    selected.push_back(static_cast<int>(v));
    heights.push_back(h);
    above.push_back(p);
  }
  std::vector<VoxelCluster> out;
  if (above.empty()) return out;

  // Euclidean clustering: connected components of "within tolerance",
  // exactly what pcl::EuclideanClusterExtraction computes. Size limits are
  // applied later, in full-resolution points.
  const float tol = options.cluster_tolerance_m;
  const CellIndex index(above, tol);
  std::vector<int> label(above.size(), -1);
  std::vector<std::vector<int>> clusters;
  std::vector<int> queue;
  for (size_t seed = 0; seed < above.size(); ++seed) {
    if (label[seed] >= 0) continue;
    const int c = static_cast<int>(clusters.size());
    queue.assign(1, static_cast<int>(seed));
    label[seed] = c;
    for (size_t head = 0; head < queue.size(); ++head) {
      internal::PollCancel();
      index.ForEachWithin(above[queue[head]], tol, [&](int j, float) {
        if (label[j] < 0) {
          label[j] = c;
          queue.push_back(j);
        }
      });
    }
    clusters.push_back(queue);
  }

  // Attach each floating cluster to the nearest other cluster in reach.
  const int n = static_cast<int>(clusters.size());
  std::vector<float> lowest(n, std::numeric_limits<float>::infinity());
  for (int c = 0; c < n; ++c) {
    for (int i : clusters[c]) lowest[c] = std::min(lowest[c], heights[i]);
  }
  std::vector<int> parent(n);
  std::iota(parent.begin(), parent.end(), 0);
  const float contact = options.min_object_height_m + kContactSlackM;
  const float reach = kAttachTolerances * tol;
  for (int c = 0; c < n; ++c) {
    if (lowest[c] <= contact) continue;
    int target = -1;
    float best = std::numeric_limits<float>::infinity();
    for (int i : clusters[c]) {
      internal::PollCancel();
      index.ForEachWithin(above[i], reach, [&](int j, float d) {
        if (label[j] != c && d < best) {
          best = d;
          target = label[j];
        }
      });
    }
    if (target >= 0) parent[FindRoot(parent, c)] = FindRoot(parent, target);
  }

  std::vector<int> slot(n, -1);
  for (int c = 0; c < n; ++c) {
    const int root = FindRoot(parent, c);
    if (slot[root] < 0) {
      slot[root] = static_cast<int>(out.size());
      out.emplace_back();
    }
    VoxelCluster& vc = out[slot[root]];
    for (int i : clusters[c]) {
      const int v = selected[i];
      vc.voxels.push_back(v);
      vc.weight += grid.weight[v];
      vc.min_height = std::min(vc.min_height, heights[i]);
      vc.max_height = std::max(vc.max_height, heights[i]);
      const Eigen::Vector2f q = frame.Project(centroids[v].getVector3fMap());
      vc.lo = vc.lo.cwiseMin(q);
      vc.hi = vc.hi.cwiseMax(q);
    }
  }
  out.erase(std::remove_if(out.begin(), out.end(),
                           [](const VoxelCluster& c) {
                             const float width = (c.hi - c.lo).maxCoeff();
                             return c.max_height < kFlatMaxHeightM &&
                                    c.max_height - c.min_height <
                                        kFlatRatio * width;
                           }),
            out.end());
  return out;
}

// Full-res points of the clusters standing on the candidate's plane, with
// the other candidates' inliers excluded.
Support SupportedWeight(const Grid& grid, const std::vector<Candidate>& cands,
                        size_t which, const SegmentationOptions& options) {
  std::vector<char> excluded(grid.centroids->size(), 0);
  for (size_t j = 0; j < cands.size(); ++j) {
    if (j == which) continue;
    for (int v : cands[j].inliers) excluded[v] = 1;
  }
  Support out;
  for (const auto& c :
       ClusterVoxels(grid, *cands[which].frame, options, &excluded)) {
    out.Add(c.weight, c.min_height, options);
  }
  return out;
}

// Picks the plane that objects stand on: a plane that supports clusters beats
// one that does not (a wall behind a table supports nothing once the table's
// own points are excluded); among equals, more points (full resolution, so
// nearer planes weigh more) and a plane facing the sensor win.
// supported_weight(i): the Support of candidate i, full-res points of the
// clusters above it (SupportedWeight, or its organized-frame estimate).
template <typename SupportedFn>
size_t ChooseCandidate(std::vector<Candidate>* cands,
                       const SegmentationOptions& options,
                       SupportedFn&& supported_weight) {
  if (cands->size() == 1) return 0;
  size_t best = 0;
  bool best_supports = false;
  double best_score = -1;
  for (size_t i = 0; i < cands->size(); ++i) {
    Candidate& c = (*cands)[i];
    const Support support = supported_weight(i);
    c.supported = support.supported;
    c.hosted = support.hosted;
    const bool supports = c.supported >= options.min_cluster_points;
    const double facing = std::min(1.0f, c.facing / kFullFacingCos);
    const double score = facing * static_cast<double>(c.weight + c.supported);
    if ((supports && !best_supports) ||
        (supports == best_supports && score > best_score)) {
      best = i;
      best_supports = supports;
      best_score = score;
    }
  }
  // The candidate parallel to `from` that lies nearest the sensor, by more
  // than the margin each time it replaces the one before, among those
  // `qualifies` accepts; `from` itself when there is none.
  auto topmost_parallel = [&](size_t from, auto&& qualifies) {
    const Eigen::Vector3f n = (*cands)[from].plane.head<3>();
    size_t top = from;
    for (size_t i = 0; i < cands->size(); ++i) {
      const Candidate& c = (*cands)[i];
      if (!qualifies(c)) continue;
      if (std::abs(c.plane.head<3>().dot(n)) < kParallelCos) continue;
      if (c.plane[3] < (*cands)[top].plane[3] - kTopSurfaceMarginM) top = i;
    }
    return top;
  };
  // Objects stand on the top surface: when a parallel plane nearer the
  // sensor (a table top above the floor) also supports objects, it wins even
  // though the floor has more points. Without this, a far view picks the
  // floor and the objects on the table are "too high" to be objects.
  if (best_supports) {
    best = topmost_parallel(best, [&](const Candidate& c) {
      return c.supported >= options.min_cluster_points;
    });
  }
  // The same for a top surface whose objects do not visibly reach it (seen
  // steeply from above, a sitting teddy's lowest visible point is 6 cm up;
  // noise eats the bottoms): a parallel plane nearer the sensor wins when
  // the object weight above it exceeds what the chosen plane supports.
  const long chosen_supported = (*cands)[best].supported;
  best = topmost_parallel(best, [&](const Candidate& c) {
    return c.hosted >= options.min_cluster_points &&
           c.hosted > chosen_supported;
  });
  return best;
}

// Assigns every full-res point above the plane and inside its extent to the
// cluster of its voxel, or, if its voxel's centroid fell outside the height
// band, to the nearest clustered neighbouring voxel within the tolerance.
std::vector<ObjectCluster> MapToFullResolution(
    const Cloud& scene, const Grid& grid, const PlaneFrame& frame,
    const std::vector<VoxelCluster>& clusters,
    const SegmentationOptions& options) {
  const size_t nvox = grid.centroids->size();
  std::vector<int> cluster_of(nvox, -1);
  for (size_t c = 0; c < clusters.size(); ++c) {
    for (int v : clusters[c].voxels) cluster_of[v] = static_cast<int>(c);
  }
  std::vector<std::vector<int>> members(clusters.size());
  const float tol_sq =
      options.cluster_tolerance_m * options.cluster_tolerance_m;
  for (size_t k = 0; k < grid.point_index.size(); ++k) {
    const int idx = grid.point_index[k];
    const Eigen::Vector3f p = scene[idx].getVector3fMap();
    float h = 0;
    if (!AbovePlaneInside(frame, p, options, &h)) continue;
    const int v = grid.voxel_of[k];
    int c = cluster_of[v];
    if (c < 0 && grid.table) {
      float best = tol_sq;
      const Eigen::Vector3i& cell = grid.cell[v];
      for (int dx = -1; dx <= 1; ++dx) {
        for (int dy = -1; dy <= 1; ++dy) {
          for (int dz = -1; dz <= 1; ++dz) {
            const int n = grid.table->Find(
                PackKey(cell.x() + dx, cell.y() + dy, cell.z() + dz));
            if (n < 0 || cluster_of[n] < 0) continue;
            const float d =
                (grid.centroids->points[n].getVector3fMap() - p).squaredNorm();
            if (d <= best) {
              best = d;
              c = cluster_of[n];
            }
          }
        }
      }
    }
    if (c >= 0) members[c].push_back(idx);
  }

  std::vector<ObjectCluster> out;
  for (auto& m : members) {
    const long size = static_cast<long>(m.size());
    if (size < options.min_cluster_points ||
        size > options.max_cluster_points) {
      continue;
    }
    ObjectCluster obj;
    obj.cloud.reset(new Cloud);
    obj.cloud->header = scene.header;
    obj.cloud->sensor_origin_ = scene.sensor_origin_;
    obj.cloud->sensor_orientation_ = scene.sensor_orientation_;
    obj.cloud->points.reserve(m.size());
    for (int idx : m) obj.cloud->points.push_back(scene[idx]);
    obj.cloud->width = static_cast<uint32_t>(m.size());
    obj.cloud->height = 1;
    obj.cloud->is_dense = true;
    obj.indices = std::move(m);
    out.push_back(std::move(obj));
  }
  // Indices within a cluster ascend, so the first index breaks size ties
  // deterministically.
  std::sort(out.begin(), out.end(),
            [](const ObjectCluster& a, const ObjectCluster& b) {
              if (a.indices.size() != b.indices.size()) {
                return a.indices.size() > b.indices.size();
              }
              return a.indices.front() < b.indices.front();
            });
  return out;
}

Status TooFewPoints(long finite, const SegmentationOptions& options) {
  return InvalidArgumentError(
      "scene has " + std::to_string(finite) + " finite points within " +
      std::to_string(options.max_range_m) +
      " m of the sensor, fewer than min_cluster_points (" +
      std::to_string(options.min_cluster_points) + ")");
}

Status ValidateOptions(const SegmentationOptions& o) {
  auto bad = [](const std::string& what) {
    return InvalidArgumentError("SegmentationOptions: " + what);
  };
  if (!(o.voxel_leaf_m >= 0.0f) || !std::isfinite(o.voxel_leaf_m)) {
    return bad("voxel_leaf_m must be finite and >= 0");
  }
  if (o.voxel_leaf_m > 0.0f && o.voxel_leaf_m < 1e-4f) {
    return bad("voxel_leaf_m must be 0 or >= 0.1 mm");
  }
  if (!(o.max_range_m > 0.0f) || o.max_range_m > 1000.0f) {
    return bad("max_range_m must be in (0, 1000]");
  }
  // Grid keys hold +-2^20 cells per axis.
  constexpr float kMaxCellsPerAxis = 1e6f;
  if (o.voxel_leaf_m > 0.0f &&
      o.max_range_m / o.voxel_leaf_m > kMaxCellsPerAxis) {
    return bad("max_range_m / voxel_leaf_m must be <= 1e6");
  }
  if (!(o.plane_distance_threshold_m > 0.0f)) {
    return bad("plane_distance_threshold_m must be > 0");
  }
  if (o.plane_max_iterations <= 0) {
    return bad("plane_max_iterations must be > 0");
  }
  if (!std::isfinite(o.min_object_height_m) ||
      !std::isfinite(o.max_object_height_m) ||
      !(o.min_object_height_m < o.max_object_height_m)) {
    return bad("need finite min_object_height_m < max_object_height_m");
  }
  if (!(o.cluster_tolerance_m > 0.0f) ||
      !std::isfinite(o.cluster_tolerance_m)) {
    return bad("cluster_tolerance_m must be finite and > 0");
  }
  if (o.max_range_m / o.cluster_tolerance_m > kMaxCellsPerAxis) {
    return bad("max_range_m / cluster_tolerance_m must be <= 1e6");
  }
  if (o.min_cluster_points < 1 || o.max_cluster_points < o.min_cluster_points) {
    return bad("need 1 <= min_cluster_points <= max_cluster_points");
  }
  return OkStatus();
}

// --- Organized frames --------------------------------------------------------
//
// A depth image back-projected through a pinhole camera keeps neighbouring
// surface points in neighbouring pixels, so the voxel hash is not needed:
// the candidate planes are fitted and scored on a strided pixel subsample,
// and the objects are connected components of the pixel grid. The decisions
// are the voxel path's (same candidates, walls, choice, floating fragments,
// flat residue, full-resolution sizes); only where they are computed
// changes. Per VGA frame: one pass over the pixels for the plane's inliers
// and the object mask, union-find over the mask, everything else on the
// ~15-19k samples.

// Pixel stride of the subsample for plane fitting and candidate scoring:
// every 4th pixel of every 4th row. It stands in for the voxel grid: at
// 0.5-2 m a sample covers 4-15 mm, the scale of the 5 mm voxels.
constexpr int kSampleStride = 4;
// Cluster tolerance of the sampled support estimate, in pixel tolerances
// (see SupportedWeightOrganized).
constexpr float kSupportToleranceFactor = 3.0f;
// Pinhole check (IsPinholeImage): this share of the samples must reproject
// within kPinholeMaxResidualPx of their own pixel.
constexpr double kPinholeMinShare = 0.99;
constexpr double kPinholeMaxResidualPx = 1.0;
constexpr long kPinholeMinSamples = 32;
// The focal length SegmentationOptions::min_cluster_points is meant for
// (Kinect v1 VGA), and the fewest points a scaled limit may ask for.
constexpr double kReferenceFocalPx = 525.0;
constexpr int kMinClusterPointsFloor = 40;
// A piece below min_cluster_points that stands on the table is kept aside
// as a fragment (internal::Fragments) when it has at least this share of
// the limit, and at least kMinFragmentPoints: at 1.4-2 m a small mug splits
// into halves of 120-145 points each (150 is the VGA limit), and a half
// that alone would be dropped completes the other.
constexpr double kFragmentShare = 0.25;
constexpr long kMinFragmentPoints = 20;
// RANSAC: fixed seed (repeatable answers), PCL's stopping rule.
constexpr uint32_t kRansacSeed = 12345;
constexpr double kRansacConfidence = 0.99;
// Hypotheses are scored in blocks of this many points and abandoned once the
// rest of the points cannot lift them above the best one.
constexpr int kRansacBlock = 128;
// Hypotheses are scored on at most this many samples (an even subsample).
constexpr size_t kRansacSamplePixels = 2000;

// True when the cloud is organized and its pixel (u, v) is where its point
// projects through some pinhole camera (fx, fy, cx, cy fitted by least
// squares on the samples). Only then are pixel neighbours also neighbours
// in space; anything else (points scattered into a grid, a cloud already
// moved to another frame) takes the voxel path.
// The focal length (pixels, geometric mean of fx and fy) when the cloud is
// a pinhole depth image, else 0.
double PinholeFocalPx(const Cloud& scene) {
  const int w = static_cast<int>(scene.width);
  const int h = static_cast<int>(scene.height);
  if (w < 2 || h < 2 || scene.size() != static_cast<size_t>(w) * h) {
    return false;
  }
  double n = 0, sx = 0, sxx = 0, sxu = 0, su = 0;
  double sy = 0, syy = 0, syv = 0, sv = 0;
  long finite = 0;
  for (int v = 0; v < h; v += kSampleStride) {
    for (int u = 0; u < w; u += kSampleStride) {
      const Point& p = scene.points[static_cast<size_t>(v) * w + u];
      if (!IsFinite(p)) continue;
      ++finite;
      if (!(p.z > 0.0f)) continue;
      const double x = p.x / p.z, y = p.y / p.z;
      n += 1;
      sx += x, sxx += x * x, sxu += x * u, su += u;
      sy += y, syy += y * y, syv += y * v, sv += v;
    }
  }
  if (finite < kPinholeMinSamples || n < kPinholeMinSamples) return 0.0;
  const double dx = n * sxx - sx * sx, dy = n * syy - sy * sy;
  if (!(dx > 0) || !(dy > 0)) return 0.0;
  const double fx = (n * sxu - sx * su) / dx;
  const double cx = (su - fx * sx) / n;
  const double fy = (n * syv - sy * sv) / dy;
  const double cy = (sv - fy * sy) / n;
  if (!(fx > 0) || !(fy > 0) || !std::isfinite(cx) || !std::isfinite(cy)) {
    return 0.0;
  }
  long good = 0;
  for (int v = 0; v < h; v += kSampleStride) {
    for (int u = 0; u < w; u += kSampleStride) {
      const Point& p = scene.points[static_cast<size_t>(v) * w + u];
      if (!IsFinite(p) || !(p.z > 0.0f)) continue;
      const double ru = fx * p.x / p.z + cx - u;
      const double rv = fy * p.y / p.z + cy - v;
      if (std::abs(ru) <= kPinholeMaxResidualPx &&
          std::abs(rv) <= kPinholeMaxResidualPx) {
        ++good;
      }
    }
  }
  return good >= kPinholeMinShare * static_cast<double>(finite)
             ? std::sqrt(fx * fy)
             : 0.0;
}

// The valid (finite, in range) pixels of every kSampleStride-th row and
// column, as a small grid of their own.
struct Samples {
  int w = 0, h = 0;
  std::vector<Eigen::Vector3f> pt;  // per cell; meaningful where ok
  std::vector<char> ok;
  std::vector<int> valid;  // cells with ok set, raster order
  double scale = 1.0;      // full-res valid points per valid sample (est.)
};

// Finite and within range in one comparison: a NaN coordinate makes the sum
// NaN and an infinite one makes it infinite, and both compare false.
bool InRange(const Point& p, float max_range_sq) {
  return p.x * p.x + p.y * p.y + p.z * p.z <= max_range_sq;
}

void BuildSamples(const Cloud& scene, float max_range, Samples* s) {
  const int w = static_cast<int>(scene.width);
  const int h = static_cast<int>(scene.height);
  const float max_range_sq = max_range * max_range;
  s->w = (w + kSampleStride - 1) / kSampleStride;
  s->h = (h + kSampleStride - 1) / kSampleStride;
  s->pt.assign(static_cast<size_t>(s->w) * s->h, Eigen::Vector3f::Zero());
  s->ok.assign(s->pt.size(), 0);
  for (int b = 0; b < s->h; ++b) {
    for (int a = 0; a < s->w; ++a) {
      const Point& p = scene.points[static_cast<size_t>(b) * kSampleStride * w +
                                    static_cast<size_t>(a) * kSampleStride];
      if (!InRange(p, max_range_sq)) continue;
      const int c = b * s->w + a;
      s->pt[c] = p.getVector3fMap();
      s->ok[c] = 1;
      s->valid.push_back(c);
    }
  }
}

// Four lanes of GCC/Clang vector extensions (SSE2 on baseline x86-64),
// for Ransac's scoring loop.
using RansacV4f = float __attribute__((vector_size(16)));
using RansacV4i = int32_t __attribute__((vector_size(16)));
using RansacV4d = double __attribute__((vector_size(32)));

// Plane through the largest weight of points within thr, hypotheses from
// random triples. Iterations stop as PCL's RandomSampleConsensus stops
// (enough for kRansacConfidence given the best inlier share so far), at
// most max_iterations.
bool Ransac(const std::vector<Eigen::Vector3f>& pts,
            const std::vector<float>& weight, float thr, int max_iterations,
            std::mt19937* rng, Eigen::Vector4f* out) {
  const int n = static_cast<int>(pts.size());
  if (n < 3) return false;
  const int blocks = (n + kRansacBlock - 1) / kRansacBlock;
  std::vector<double> rest(blocks + 1, 0.0);  // weight of blocks >= b
  for (int b = blocks - 1; b >= 0; --b) {
    double sum = 0;
    for (int k = b * kRansacBlock; k < std::min(n, (b + 1) * kRansacBlock);
         ++k) {
      sum += weight[k];
    }
    rest[b] = rest[b + 1] + sum;
  }
  // The points one array per axis, padded to whole blocks with NaN (never
  // within thr), so that a hypothesis is scored four points at a time: the
  // scalar loop was ~40 % of the plane search. Each lane computes what the
  // scalar test did, |n.x * x + (n.y * y + n.z * z) + d| <= thr in float
  // (Eigen's order for a 3-vector dot), and the weights of the inliers are
  // summed in double, where a sum of up to kRansacSamplePixels float z^2
  // (z above 2 cm) is exact in any order: scores, and so the chosen plane,
  // are the scalar loop's.
  static_assert(kRansacBlock % 4 == 0);
  const std::size_t padded = static_cast<std::size_t>(blocks) * kRansacBlock;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  std::vector<float> xs(padded, nan), ys(padded, nan), zs(padded, nan),
      ws(padded, 0.0f);
  for (int k = 0; k < n; ++k) {
    xs[k] = pts[k].x();
    ys[k] = pts[k].y();
    zs[k] = pts[k].z();
    ws[k] = weight[k];
  }
  auto load = [](const float* p) {
    RansacV4f v;
    std::memcpy(&v, p, sizeof(v));
    return v;
  };
  const RansacV4i abs_mask = RansacV4i{} + 0x7fffffff;
  const RansacV4f th = RansacV4f{} + thr;
  std::uniform_int_distribution<int> pick(0, n - 1);
  double best_score = -1;
  double needed = max_iterations;
  int iterations = 0, skipped = 0;
  const int max_skipped = 10 * max_iterations;
  while (iterations < max_iterations && iterations < needed &&
         skipped < max_skipped) {
    const int i0 = pick(*rng), i1 = pick(*rng), i2 = pick(*rng);
    Eigen::Vector3f nrm = (pts[i1] - pts[i0]).cross(pts[i2] - pts[i0]);
    const float len = nrm.norm();
    if (i0 == i1 || i0 == i2 || i1 == i2 || !(len > 1e-12f)) {
      ++skipped;
      continue;
    }
    ++iterations;
    nrm /= len;
    const float d = -nrm.dot(pts[i0]);
    const RansacV4f vx = RansacV4f{} + nrm.x(), vy = RansacV4f{} + nrm.y(),
                    vz = RansacV4f{} + nrm.z(), vd = RansacV4f{} + d;
    double score = 0;
    int count = 0;
    bool abandoned = false;
    for (int b = 0; b < blocks && !abandoned; ++b) {
      RansacV4d sum{};
      RansacV4i inside{};
      for (std::size_t k = static_cast<std::size_t>(b) * kRansacBlock,
                       end = k + kRansacBlock;
           k < end; k += 4) {
        const RansacV4f dist =
            vx * load(&xs[k]) + (vy * load(&ys[k]) + vz * load(&zs[k])) + vd;
        const RansacV4f a = (RansacV4f)((RansacV4i)dist & abs_mask);
        const RansacV4i in = a <= th;  // -1 where inside, NaN never is
        const RansacV4f w = (RansacV4f)((RansacV4i)load(&ws[k]) & in);
        sum += __builtin_convertvector(w, RansacV4d);
        inside -= in;
      }
      score += (sum[0] + sum[1]) + (sum[2] + sum[3]);
      count += inside[0] + inside[1] + inside[2] + inside[3];
      abandoned = score + rest[b + 1] <= best_score;
    }
    if (abandoned || score <= best_score) continue;
    best_score = score;
    *out = Eigen::Vector4f(nrm.x(), nrm.y(), nrm.z(), d);
    const double share = static_cast<double>(count) / n;
    const double p_all = share * share * share;
    if (p_all >= 1.0) {
      needed = 0;
    } else if (p_all > 0.0) {
      needed = std::log(1.0 - kRansacConfidence) / std::log(1.0 - p_all);
    }
  }
  return best_score > 0;
}

// Least-squares plane of the points (smallest principal axis through their
// mean), as PCL's optimizeModelCoefficients computes it on voxels: each
// pixel weighted by its footprint z^2, so that the fit, like the voxel
// grid's, weighs the surface by area rather than by pixel count.
Eigen::Vector4f RefitPlane(const std::vector<Eigen::Vector3f>& pts,
                           const std::vector<int>& which) {
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  double total = 0;
  for (int i : which) {
    const double w = static_cast<double>(pts[i].z()) * pts[i].z();
    mean += w * pts[i].cast<double>();
    total += w;
  }
  mean /= total;
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (int i : which) {
    const double w = static_cast<double>(pts[i].z()) * pts[i].z();
    const Eigen::Vector3d q = pts[i].cast<double>() - mean;
    cov += w * q * q.transpose();
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig;
  eig.computeDirect(cov);
  const Eigen::Vector3d n = eig.eigenvectors().col(0);
  return Eigen::Vector4d(n.x(), n.y(), n.z(), -n.dot(mean)).cast<float>();
}

// LargestPatch on the samples. Connectivity is that of the pixels between
// them: two inlier samples next to each other in the sample grid are joined
// when every pixel on the row (column) between them is a plane inlier and
// no step along it exceeds two patch cells, the gap the voxel path's
// 8-neighbourhood of kPatchCellM cells bridges. (Plane-coordinate cells of
// the samples themselves would break a plane seen at a grazing angle, whose
// samples lie far more than a cell apart.)
Patches LargestPatchOrganized(const Cloud& scene, const Samples& s,
                              const std::vector<int>& inliers,
                              const std::vector<int>& cand_of, int k,
                              const Eigen::Vector4f& plane, float thr,
                              const PlaneFrame& frame) {
  const int w = static_cast<int>(scene.width);
  const int h = static_cast<int>(scene.height);
  const float step_sq = 4.0f * kPatchCellM * kPatchCellM;
  std::vector<int> parent(s.pt.size(), -1);
  for (int c : inliers) parent[c] = c;
  auto root = [&](int i) { return internal::FindRoot(parent, i); };
  // The pixel path from sample c to the next sample along (du, dv).
  auto path_ok = [&](int c, int du, int dv) {
    const int u0 = (c % s.w) * kSampleStride, v0 = (c / s.w) * kSampleStride;
    Eigen::Vector3f prev = s.pt[c];
    for (int t = 1; t <= kSampleStride; ++t) {
      const int u = u0 + t * du, v = v0 + t * dv;
      if (u >= w || v >= h) return false;
      const Eigen::Vector3f p =
          scene.points[static_cast<size_t>(v) * w + u].getVector3fMap();
      // Negated comparisons: a NaN point fails them.
      if (!(std::abs(plane.head<3>().dot(p) + plane[3]) <= thr)) return false;
      if (!((p - prev).squaredNorm() <= step_sq)) return false;
      prev = p;
    }
    return true;
  };
  for (int c : inliers) {
    const int a = c % s.w, b = c / s.w;
    if (a + 1 < s.w && cand_of[c + 1] == k && path_ok(c, 1, 0)) {
      const int x = root(c), y = root(c + 1);
      if (x != y) parent[std::max(x, y)] = std::min(x, y);
    }
    if (b + 1 < s.h && cand_of[c + s.w] == k && path_ok(c, 0, 1)) {
      const int x = root(c), y = root(c + s.w);
      if (x != y) parent[std::max(x, y)] = std::min(x, y);
    }
  }
  // Patches in order of their lowest sample (deterministic ids).
  std::vector<int> patch_of_root(s.pt.size(), -1);
  std::vector<std::vector<Eigen::Vector2d>> points;
  std::vector<int> patch(inliers.size());
  for (size_t i = 0; i < inliers.size(); ++i) {
    const int r = root(inliers[i]);
    if (patch_of_root[r] < 0) {
      patch_of_root[r] = static_cast<int>(points.size());
      points.emplace_back();
    }
    patch[i] = patch_of_root[r];
    points[patch[i]].push_back(frame.Project(s.pt[inliers[i]]).cast<double>());
  }
  const std::vector<char> keep = ChooseTablePatches(points);
  size_t heaviest = 0;
  for (size_t i = 1; i < points.size(); ++i) {
    if (points[i].size() > points[heaviest].size()) heaviest = i;
  }
  return CollectPatches(inliers.size(), patch, keep, heaviest, [&](size_t i) {
    return frame.Project(s.pt[inliers[i]]);
  });
}

// FitCandidates on the samples: inliers are sample cells, weights are
// estimated full-res points (samples x Samples::scale). cand_of[cell] is
// the candidate whose inliers hold the cell, -1 for none.
std::vector<Candidate> FitCandidatesOrganized(
    const Cloud& scene, const Samples& s, long full_valid,
    const SegmentationOptions& options, std::vector<int>* cand_of) {
  std::vector<Candidate> out;
  cand_of->assign(s.pt.size(), -1);
  std::vector<int> remaining = s.valid;
  long remaining_weight = full_valid;
  long first_weight = 0;
  const float thr = options.plane_distance_threshold_m;
  std::mt19937 rng(kRansacSeed);
  std::vector<Eigen::Vector3f> sub;
  std::vector<float> sub_weight;
  for (int k = 0; k < kMaxPlaneCandidates && remaining.size() >= 3; ++k) {
    if (k > 0 && remaining_weight < kMinCandidateShare * first_weight) break;
    // Hypotheses scored on an even subsample, weighted by z^2 (a pixel's
    // footprint) so that, as with voxels, a surface counts by its area and
    // near clutter does not outweigh the support.
    const size_t stride = remaining.size() / kRansacSamplePixels + 1;
    sub.clear();
    sub_weight.clear();
    for (size_t i = 0; i < remaining.size(); i += stride) {
      const Eigen::Vector3f& p = s.pt[remaining[i]];
      sub.push_back(p);
      sub_weight.push_back(p.z() * p.z());
    }
    Eigen::Vector4f coarse;
    if (!Ransac(sub, sub_weight, thr, options.plane_max_iterations, &rng,
                &coarse)) {
      break;
    }
    auto select = [&](const Eigen::Vector4f& plane) {
      std::vector<int> in;
      for (int c : remaining) {
        if (std::abs(plane.head<3>().dot(s.pt[c]) + plane[3]) <= thr) {
          in.push_back(c);
        }
      }
      return in;
    };
    std::vector<int> inliers = select(coarse);
    if (inliers.size() < 3) break;
    Eigen::Vector4f refined = RefitPlane(s.pt, inliers);
    if (!refined.allFinite()) refined = coarse;
    inliers = select(refined);
    if (inliers.size() < 3) break;

    Candidate cand;
    cand.plane = Orient(Eigen::VectorXf(refined));
    if (!cand.plane.allFinite() || cand.plane.head<3>().norm() < 0.5f) break;
    cand.weight = std::lround(static_cast<double>(inliers.size()) * s.scale);
    Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
    for (int c : inliers) centroid += s.pt[c].cast<double>();
    if (k == 0) first_weight = cand.weight;
    if (cand.weight < options.min_cluster_points ||
        cand.weight < kMinCandidateShare * first_weight) {
      break;
    }
    centroid /= static_cast<double>(inliers.size());
    const Eigen::Vector3f ray = centroid.cast<float>().normalized();
    cand.facing = std::abs(ray.dot(cand.plane.head<3>()));
    if (!std::isfinite(cand.facing)) cand.facing = 0.0f;

    cand.frame = std::make_unique<PlaneFrame>(cand.plane);
    for (int c : inliers) (*cand_of)[c] = k;
    Patches patches = LargestPatchOrganized(scene, s, inliers, *cand_of, k,
                                            cand.plane, thr, *cand.frame);
    cand.frame->BuildHull(patches.largest);
    cand.joined_extent = std::move(patches.joined);
    remaining_weight -= cand.weight;
    cand.inliers = std::move(inliers);
    out.push_back(std::move(cand));

    std::vector<int> next;
    next.reserve(remaining.size());
    for (int c : remaining) {
      if ((*cand_of)[c] < 0) next.push_back(c);
    }
    remaining = std::move(next);
  }
  return out;
}

// One connected component of the pixel (or sample) grid.
struct PixelCluster {
  long points = 0;  // grid cells
  float min_height = std::numeric_limits<float>::infinity();
  float max_height = -std::numeric_limits<float>::infinity();
  Eigen::Vector2f lo = Eigen::Vector2f::Constant(
      std::numeric_limits<float>::infinity());  // plane-coordinate box
  Eigen::Vector2f hi = -lo;
};

// ClusterVoxels on a w x h grid: `cells` are the cells above the plane and
// inside its extent, in raster order; at(i) is cell i's point.
//
// Euclidean clustering on the grid: a cell joins the previous mask cell of
// its row and of its column, however many unmasked cells (NaN, the plane,
// a wall) lie between, and its two upper diagonal neighbours, whenever the
// two points are within cluster_tolerance_m. So a depth shadow or a strip
// of floor seen through a gap does not split a surface whose two sides are
// within the tolerance in space, as 3D Euclidean clustering would not.
// Floating fragments then join the nearest other component within
// kAttachTolerances tolerances (searched among the components' outline
// cells, where the nearest points of two components lie), and flat residue
// is dropped. Returns the clusters; (*label)[i] is i's cluster or -1.
// Every pass runs over `cells`, never over the whole grid.
template <typename PointAt>
std::vector<PixelCluster> ClusterGrid(int w, int h,
                                      const std::vector<int>& cells, PointAt at,
                                      const PlaneFrame& frame,
                                      const SegmentationOptions& options,
                                      std::vector<int>* label) {
  const float tol = options.cluster_tolerance_m;
  const float tol_sq = tol * tol;
  const size_t n = static_cast<size_t>(w) * h;
  label->assign(n, -1);
  int* parent = label->data();
  // Roots are the smallest index of their component, so every parent
  // precedes its child in raster order. parent[j] >= 0 marks the cells
  // already visited, i.e. the masked ones before the current cell.
  auto join = [&](int a, int b) {
    a = FindRoot(parent, a);
    b = FindRoot(parent, b);
    if (a == b) return;
    if (a < b) {
      parent[b] = a;
    } else {
      parent[a] = b;
    }
  };
  std::vector<int> last_in_col(w, -1);
  int v = 0, row_start = 0, last_in_row = -1;
  for (const int i : cells) {
    while (i >= row_start + w) {
      ++v;
      row_start += w;
      last_in_row = -1;
    }
    const int u = i - row_start;
    parent[i] = i;
    const Eigen::Vector3f p = at(i);
    auto link = [&](int j) {
      if ((at(j) - p).squaredNorm() > tol_sq) return false;
      join(i, j);
      return true;
    };
    const bool left =
        last_in_row >= 0 && link(last_in_row) && last_in_row == i - 1;
    const bool up =
        last_in_col[u] >= 0 && link(last_in_col[u]) && last_in_col[u] == i - w;
    // With both direct neighbours joined, the diagonal ones are almost
    // always joined through them already: skip the two look-ups.
    if (v > 0 && !(left && up)) {
      if (u > 0 && parent[i - w - 1] >= 0) link(i - w - 1);
      if (u + 1 < w && parent[i - w + 1] >= 0) link(i - w + 1);
    }
    last_in_row = i;
    last_in_col[u] = i;
  }
  // Components, numbered in raster order of their roots.
  std::vector<PixelCluster> comps;
  std::vector<int>& comp = *label;  // reused: root index -> component id
  for (const int i : cells) {
    const int p = parent[i];
    if (p == i) {
      comp[i] = -2 - static_cast<int>(comps.size());
      comps.emplace_back();
    } else {
      comp[i] = comp[p];  // p < i: already final
    }
  }
  for (const int i : cells) {
    const int c = -2 - comp[i];
    comp[i] = c;
    PixelCluster& pc = comps[c];
    ++pc.points;
    const Eigen::Vector3f p = at(i);
    const float hh = frame.Height(p);
    pc.min_height = std::min(pc.min_height, hh);
    pc.max_height = std::max(pc.max_height, hh);
    const Eigen::Vector2f q = frame.Project(p);
    pc.lo = pc.lo.cwiseMin(q);
    pc.hi = pc.hi.cwiseMax(q);
  }

  // Attach each floating component to the nearest other one in reach.
  const int nc = static_cast<int>(comps.size());
  std::vector<int> merged(nc);
  std::iota(merged.begin(), merged.end(), 0);
  const float contact = options.min_object_height_m + kContactSlackM;
  bool any_floating = false;
  for (const PixelCluster& pc : comps) {
    any_floating = any_floating || pc.min_height > contact;
  }
  // Outline points of different components within the tolerance join them
  // too (a mug's handle and body, whose nearest points are not row or
  // column neighbours), as Euclidean clustering would.
  (void)any_floating;
  if (nc > 1) {
    std::vector<Eigen::Vector3f> outline;
    std::vector<int> outline_comp;
    for (const int i : cells) {
      const int c = comp[i];
      const int u = i % w, v = i / w;
      const bool inner = u > 0 && u + 1 < w && v > 0 && v + 1 < h &&
                         comp[i - 1] == c && comp[i + 1] == c &&
                         comp[i - w] == c && comp[i + w] == c;
      if (inner) continue;
      outline.push_back(at(i));
      outline_comp.push_back(c);
    }
    const float reach = kAttachTolerances * tol;
    const CellIndex index(outline, reach);
    std::vector<float> best(nc, std::numeric_limits<float>::infinity());
    std::vector<int> target(nc, -1);
    for (size_t k = 0; k < outline.size(); ++k) {
      internal::PollCancel();
      const int c = outline_comp[k];
      const bool floating = comps[c].min_height > contact;
      index.ForEachWithin(outline[k], floating ? reach : tol,
                          [&](int j, float d) {
                            const int o = outline_comp[j];
                            if (o == c) return;
                            if (d <= tol_sq) {
                              merged[FindRoot(merged, c)] = FindRoot(merged, o);
                            }
                            if (floating && d < best[c]) {
                              best[c] = d;
                              target[c] = o;
                            }
                          });
    }
    for (int c = 0; c < nc; ++c) {
      if (target[c] >= 0) {
        merged[FindRoot(merged, c)] = FindRoot(merged, target[c]);
      }
    }
  }
  std::vector<int> slot(nc, -1);
  std::vector<PixelCluster> out;
  for (int c = 0; c < nc; ++c) {
    const int root = FindRoot(merged, c);
    if (slot[root] < 0) {
      slot[root] = static_cast<int>(out.size());
      out.emplace_back();
    }
    PixelCluster& o = out[slot[root]];
    const PixelCluster& pc = comps[c];
    o.points += pc.points;
    o.min_height = std::min(o.min_height, pc.min_height);
    o.max_height = std::max(o.max_height, pc.max_height);
    o.lo = o.lo.cwiseMin(pc.lo);
    o.hi = o.hi.cwiseMax(pc.hi);
  }
  // Flat residue: its cells get -1, the others their cluster's new number.
  std::vector<int> renumber(out.size(), -1);
  std::vector<PixelCluster> kept;
  for (size_t k = 0; k < out.size(); ++k) {
    const PixelCluster& c = out[k];
    const float width = (c.hi - c.lo).maxCoeff();
    if (c.max_height < kFlatMaxHeightM &&
        c.max_height - c.min_height < kFlatRatio * width) {
      continue;
    }
    renumber[k] = static_cast<int>(kept.size());
    kept.push_back(c);
  }
  std::vector<int> final_of(nc);
  for (int c = 0; c < nc; ++c)
    final_of[c] = renumber[slot[FindRoot(merged, c)]];
  for (const int i : cells) comp[i] = final_of[comp[i]];
  return kept;
}

// SupportedWeight on the samples.
Support SupportedWeightOrganized(const Samples& s,
                                 const std::vector<int>& cand_of,
                                 const std::vector<Candidate>& cands,
                                 size_t which,
                                 const SegmentationOptions& options) {
  const PlaneFrame& frame = *cands[which].frame;
  std::vector<int> cells;
  for (int c : s.valid) {
    if (cand_of[c] >= 0 && cand_of[c] != static_cast<int>(which)) continue;
    const float h = frame.Height(s.pt[c]);
    if (h < options.min_object_height_m || h > options.max_object_height_m) {
      continue;
    }
    if (!frame.InsideFast(frame.Project(s.pt[c]))) continue;
    cells.push_back(c);
  }
  std::vector<int> label;
  // Samples lie kSampleStride pixels apart, so neighbouring samples of one
  // surface are up to kSampleStride times farther apart than neighbouring
  // pixels: with the pixel tolerance a small far object (a mug at 1.5 m,
  // ~20 samples) broke into specks below min_cluster_points, its table
  // "supported" nothing and the floor won. This is only the support
  // estimate; the objects themselves are clustered at full resolution.
  SegmentationOptions support_options = options;
  support_options.cluster_tolerance_m =
      options.cluster_tolerance_m * kSupportToleranceFactor;
  const auto clusters = ClusterGrid(
      s.w, s.h, cells, [&](int i) { return s.pt[i]; }, frame, support_options,
      &label);
  Support out;
  for (const PixelCluster& c : clusters) {
    out.Add(std::lround(static_cast<double>(c.points) * s.scale), c.min_height,
            options);
  }
  return out;
}

// floating_min_points: the size limit of a cluster that does not reach down
// to the table (a fragment: the top face of a box seen edge-on, noise);
// options.min_cluster_points is that of one standing on it.
// fragments (may be null) receives the clusters below the size limit that
// stand on the table (internal::Fragments), in cluster order.
StatusOr<SceneSegmentation> SegmentOrganized(
    const Cloud& scene, const SegmentationOptions& options,
    long floating_min_points, std::vector<ObjectCluster>* fragments) {
  const int w = static_cast<int>(scene.width);
  const int h = static_cast<int>(scene.height);
  const size_t n = scene.size();
  const float max_range_sq = options.max_range_m * options.max_range_m;
  auto count_valid = [&] {
    long valid = 0;
    for (size_t i = 0; i < n; ++i) {
      valid += InRange(scene.points[i], max_range_sq) ? 1 : 0;
    }
    return valid;
  };
  // The exact count of valid points is a by-product of the mask pass below;
  // until then the samples estimate it (it only scales candidate weights).
  // A separate counting pass is made only where the answer may be an error.
  Samples s;
  BuildSamples(scene, options.max_range_m, &s);
  long estimate =
      static_cast<long>(s.valid.size()) * kSampleStride * kSampleStride;
  bool counted = false;
  if (estimate < 4L * options.min_cluster_points) {
    estimate = count_valid();
    counted = true;
    if (estimate < options.min_cluster_points) {
      return TooFewPoints(estimate, options);
    }
  }
  s.scale = s.valid.empty() ? 1.0
                            : static_cast<double>(estimate) /
                                  static_cast<double>(s.valid.size());
  std::vector<int> cand_of;
  std::vector<Candidate> cands =
      FitCandidatesOrganized(scene, s, estimate, options, &cand_of);
  if (cands.empty()) {
    if (!counted) {
      const long valid = count_valid();
      if (valid < options.min_cluster_points) {
        return TooFewPoints(valid, options);
      }
    }
    return NotFoundError("no supporting plane found");
  }
  const size_t best = ChooseCandidate(&cands, options, [&](size_t i) {
    return SupportedWeightOrganized(s, cand_of, cands, i, options);
  });
  const Candidate& chosen = cands[best];
  PlaneFrame& frame = *cands[best].frame;
  if (!chosen.joined_extent.empty()) frame.BuildHull(chosen.joined_extent);
  // 2 cm cells (at most 64k): the per-pixel hull test below is mostly one
  // look-up.
  frame.BuildRaster(0.02f, 1 << 16);

  // Walls, as in SegmentSceneImpl. A pixel belongs to a wall when it would
  // be among the wall candidate's inliers: within the threshold of its
  // plane and of no plane fitted before it.
  const float thr = options.plane_distance_threshold_m;
  std::vector<size_t> walls;
  for (size_t j = 0; j < cands.size(); ++j) {
    if (IsWall(cands, best, j, [&](int c) { return s.pt[c]; })) {
      walls.push_back(j);
    }
  }
  auto on_wall = [&](const Eigen::Vector3f& p) {
    for (size_t j : walls) {
      auto near = [&](size_t k) {
        return std::abs(cands[k].plane.head<3>().dot(p) + cands[k].plane[3]) <=
               thr;
      };
      if (!near(j)) continue;
      bool earlier = false;
      for (size_t k = 0; k < j && !earlier; ++k) earlier = near(k);
      if (!earlier) return true;
    }
    return false;
  };

  SceneSegmentation result;
  result.plane.coefficients = chosen.plane;
  const Eigen::Vector3f normal = chosen.plane.head<3>();
  const float offset = chosen.plane[3];
  // The "above the table" cut follows the sensor's own noise, measured on
  // this frame's table: max(min_object_height_m, kNoiseCutSigmas * sigma(r)
  // * |cos(ray, normal)|) at range r. On a Kinect v1 at <= 1.2 m that is the
  // fixed 8 mm; on a noisier camera it keeps the table's noise tail from
  // forming a table-sized "object" (internal::FitPlaneNoise, scene_refine.h).
  const internal::DepthNoise noise = internal::FitPlaneNoise(
      scene, chosen.plane, kNoiseBandM, options.max_range_m, kNoiseStride);
  // One pass over every pixel, in contiguous row bands on up to
  // options.threads threads; the bands' cells concatenated in order and
  // their counts summed are exactly one thread's.
  struct Band {
    std::vector<int> cells;
    int inliers = 0;
    long valid = 0;
    float max_cut = 0.0f;
  };
  const std::size_t bands = static_cast<std::size_t>(
      std::clamp(options.threads, 1, std::max(1, h / 64)));
  std::vector<Band> band(bands);
  internal::ParallelFor(
      bands, bands,
      [&](std::size_t b) {
        Band& out = band[b];
        const size_t begin = n * b / bands, end = n * (b + 1) / bands;
        out.cells.reserve((end - begin) / 4);
        out.max_cut = options.min_object_height_m;
        for (size_t i = begin; i < end; ++i) {
          const Point& pt = scene.points[i];
          if (!InRange(pt, max_range_sq)) continue;
          ++out.valid;
          const Eigen::Vector3f p = pt.getVector3fMap();
          const float hh = normal.dot(p) + offset;
          if (std::abs(hh) <= thr) ++out.inliers;
          // Below the fixed minimum is below any cut (the cut only grows
          // from it): most pixels are the table's, and need no range or
          // noise then.
          if (hh > options.max_object_height_m ||
              hh < options.min_object_height_m) {
            continue;
          }
          float cut = options.min_object_height_m;
          if (noise.samples > 0) {
            const float r = p.norm();
            cut = std::max(cut, kNoiseCutSigmas * noise.Sigma(r) *
                                    std::abs(normal.dot(p)) / r);
          }
          if (hh < cut) continue;
          out.max_cut = std::max(out.max_cut, cut);
          if (!frame.InsideRaster(frame.Project(p))) continue;
          if (!walls.empty() && on_wall(p)) continue;
          out.cells.push_back(static_cast<int>(i));
        }
        return true;
      },
      [] { return false; });
  float max_cut = options.min_object_height_m;
  std::vector<int> cells;
  int inliers = 0;
  long valid = 0;
  {
    std::size_t total = 0;
    for (const Band& b : band) total += b.cells.size();
    cells.reserve(total);
  }
  for (const Band& b : band) {
    cells.insert(cells.end(), b.cells.begin(), b.cells.end());
    inliers += b.inliers;
    valid += b.valid;
    max_cut = std::max(max_cut, b.max_cut);
  }
  if (valid < options.min_cluster_points) return TooFewPoints(valid, options);
  result.plane.inlier_count = inliers;

  std::vector<int> label;
  // A component "touches" the table when it reaches down to the cut in use.
  SegmentationOptions cluster_options = options;
  cluster_options.min_object_height_m = max_cut;
  // Neighbouring pixels of one surface differ by about sqrt(2) sigma in
  // depth; where kTolSigmas sigma at the objects' median range exceeds the
  // tolerance, the noise alone would split thin parts (a mug's rim and
  // silhouette), so the tolerance grows with it.
  if (noise.samples > 0 && !cells.empty()) {
    std::vector<float> ranges;
    for (size_t k = 0; k < cells.size(); k += 16) {
      ranges.push_back(scene.points[cells[k]].getVector3fMap().norm());
    }
    auto mid = ranges.begin() + static_cast<std::ptrdiff_t>(ranges.size() / 2);
    std::nth_element(ranges.begin(), mid, ranges.end());
    cluster_options.cluster_tolerance_m =
        std::max(options.cluster_tolerance_m,
                 std::min(kMaxNoiseToleranceM, kTolSigmas * noise.Sigma(*mid)));
  }
  const std::vector<PixelCluster> clusters = ClusterGrid(
      w, h, cells,
      [&](int i) -> Eigen::Vector3f {
        return scene.points[i].getVector3fMap();
      },
      frame, cluster_options, &label);
  std::vector<int> slot(clusters.size(), -1);
  const float contact = max_cut + kContactSlackM;
  const long full_min =
      std::max<long>(floating_min_points, options.min_cluster_points);
  // A cluster only the scaled limit lets through whose footprint box comes
  // within the floating fragments' reach (kAttachTolerances) of a full-size
  // cluster's is a piece of it (a box's side face seen edge-on, its rows
  // too far apart to join the front face), not an object of its own.
  auto host_of = [&](size_t c) -> int {
    const PixelCluster& pc = clusters[c];
    const Eigen::Vector2f eps = Eigen::Vector2f::Constant(
        kAttachTolerances * cluster_options.cluster_tolerance_m);
    for (size_t o = 0; o < clusters.size(); ++o) {
      const PixelCluster& big = clusters[o];
      if (o == c || big.points < full_min ||
          big.points > options.max_cluster_points) {
        continue;
      }
      if ((pc.lo.array() <= (big.hi + eps).array()).all() &&
          (pc.hi.array() >= (big.lo - eps).array()).all()) {
        return static_cast<int>(o);
      }
    }
    return -1;
  };
  std::vector<int> host(clusters.size(), -1);
  for (size_t c = 0; c < clusters.size(); ++c) {
    const long size = clusters[c].points;
    if (size >= options.min_cluster_points && size < full_min) {
      host[c] = host_of(c);
    }
  }
  auto new_cluster = [&](long size) {
    ObjectCluster obj;
    obj.indices.reserve(size);
    obj.cloud.reset(new Cloud);
    obj.cloud->header = scene.header;
    obj.cloud->sensor_origin_ = scene.sensor_origin_;
    obj.cloud->sensor_orientation_ = scene.sensor_orientation_;
    obj.cloud->points.reserve(size);
    obj.cloud->width = static_cast<uint32_t>(size);
    obj.cloud->height = 1;
    obj.cloud->is_dense = true;
    return obj;
  };
  // Fragments take slots -2, -3, ... (-1: the cluster is dropped).
  std::vector<ObjectCluster> pieces;
  const long fragment_min =
      std::max<long>(kMinFragmentPoints,
                     std::lround(kFragmentShare * options.min_cluster_points));
  for (size_t c = 0; c < clusters.size(); ++c) {
    const long size = clusters[c].points;
    const bool standing = clusters[c].min_height <= contact;
    const long min_points = standing ? options.min_cluster_points : full_min;
    if (size > options.max_cluster_points || host[c] >= 0) continue;
    if (size < min_points) {
      if (fragments != nullptr && standing && size >= fragment_min) {
        slot[c] = -2 - static_cast<int>(pieces.size());
        pieces.push_back(new_cluster(size));
      }
      continue;
    }
    slot[c] = static_cast<int>(result.objects.size());
    result.objects.push_back(new_cluster(size));
  }
  // Pieces go with their host (which was kept: it is full size).
  for (size_t c = 0; c < clusters.size(); ++c) {
    if (host[c] >= 0) slot[c] = slot[host[c]];
  }
  for (const int i : cells) {
    if (label[i] < 0 || slot[label[i]] == -1) continue;
    const int sl = slot[label[i]];
    ObjectCluster& obj =
        sl >= 0 ? result.objects[sl] : pieces[static_cast<size_t>(-2 - sl)];
    obj.indices.push_back(i);
    obj.cloud->points.push_back(scene.points[i]);
  }
  for (ObjectCluster& obj : result.objects) {
    obj.cloud->width = static_cast<uint32_t>(obj.cloud->points.size());
  }
  for (ObjectCluster& obj : pieces) {
    obj.cloud->width = static_cast<uint32_t>(obj.cloud->points.size());
  }
  if (fragments != nullptr) *fragments = std::move(pieces);
  std::sort(result.objects.begin(), result.objects.end(),
            [](const ObjectCluster& a, const ObjectCluster& b) {
              if (a.indices.size() != b.indices.size()) {
                return a.indices.size() > b.indices.size();
              }
              return a.indices.front() < b.indices.front();
            });
  return result;
}

StatusOr<SceneSegmentation> SegmentImage(const Cloud& scene,
                                         const SegmentationOptions& scaled,
                                         const SegmentationOptions& options);
StatusOr<SceneSegmentation> SegmentVoxels(const Cloud& scene,
                                          const SegmentationOptions& options);

StatusOr<SceneSegmentation> SegmentSceneImpl(
    const Cloud& scene, const SegmentationOptions& options) {
  MUGSHOT_RETURN_IF_ERROR(ValidateOptions(options));
  if (scene.empty()) return InvalidArgumentError("scene cloud is empty");

  const double focal_px = PinholeFocalPx(scene);
  if (focal_px > 0.0) {
    // min_cluster_points suits a Kinect-class VGA camera (f ~ 525 px); a
    // camera of another resolution sees the same object in (f / 525)^2 as
    // many pixels, so a QVGA frame lost every small mug, and a 1280 x 720
    // one kept noise specks a VGA frame drops.
    // Only objects that stand on the table get the lower limit: a fragment
    // that does not reach down to it keeps the full one.
    SegmentationOptions scaled = options;
    const double ratio = focal_px / kReferenceFocalPx;
    scaled.min_cluster_points = static_cast<int>(std::max<double>(
        std::min(options.min_cluster_points, kMinClusterPointsFloor),
        std::round(options.min_cluster_points * ratio * ratio)));
    return SegmentImage(scene, scaled, options);
  }
  return SegmentVoxels(scene, options);
}

// scaled: options with min_cluster_points for this camera's resolution;
// the voxel fallback, which does not know it, takes `options`.
StatusOr<SceneSegmentation> SegmentImage(const Cloud& scene,
                                         const SegmentationOptions& scaled,
                                         const SegmentationOptions& options) {
  {
    std::vector<ObjectCluster> fragments;
    StatusOr<SceneSegmentation> r =
        SegmentOrganized(scene, scaled, options.min_cluster_points, &fragments);
    internal::CheckCancel();
    if (r.ok() && !(r->objects.empty() && fragments.empty())) {
      internal::Fragments f;
      f.first = r->objects.size();
      f.min_group_points = static_cast<size_t>(scaled.min_cluster_points);
      r->objects.insert(r->objects.end(),
                        std::make_move_iterator(fragments.begin()),
                        std::make_move_iterator(fragments.end()));
      r->objects = internal::MergeFootprintOverlaps(
          std::move(r->objects), r->plane.coefficients, kFootprintMergeOverlap,
          Halves(options), f,
          static_cast<std::size_t>(std::max(1, options.threads)));
      internal::CheckCancel();
      internal::CreaseRule creases;
      creases.min_points = scaled.min_cluster_points;
      const std::size_t before = r->objects.size();
      r->objects = internal::SplitAtCreases(scene, std::move(r->objects),
                                            r->plane.coefficients, creases);
      if (r->objects.size() > before) {
        // A hollow object's front wall and inside may part at the rim; the
        // halves rule (not the footprint overlap, which would undo every
        // stack) puts them back together.
        r->objects = internal::MergeFootprintOverlaps(
            std::move(r->objects), r->plane.coefficients,
            kNeverFootprintMerge, Halves(options), {},
            static_cast<std::size_t>(std::max(1, options.threads)));
      }
      internal::CheckCancel();
      r->objects = internal::JoinOccludedParts(scene, std::move(r->objects),
                                               internal::OcclusionRule{});
      if (!r->objects.empty()) return r;
    }
    // The image path's table extent comes from a strided sample; on a far
    // table seen at a low angle (patchy returns) it can miss the objects'
    // part of the table. The voxel path is slower but sees every point: it
    // decides whenever the fast path found nothing.
  }
  internal::CheckCancel();
  return SegmentVoxels(scene, options);
}

StatusOr<SceneSegmentation> SegmentVoxels(const Cloud& scene,
                                          const SegmentationOptions& options) {
  Grid grid;
  BuildGrid(scene, options.max_range_m, options.voxel_leaf_m, &grid);
  if (static_cast<long>(grid.point_index.size()) < options.min_cluster_points) {
    return TooFewPoints(static_cast<long>(grid.point_index.size()), options);
  }

  std::vector<Candidate> cands = FitCandidates(grid, options);
  if (cands.empty()) return NotFoundError("no supporting plane found");
  const size_t best = ChooseCandidate(&cands, options, [&](size_t i) {
    return SupportedWeight(grid, cands, i, options);
  });
  const Candidate& chosen = cands[best];
  if (!chosen.joined_extent.empty()) {
    chosen.frame->BuildHull(chosen.joined_extent);
  }

  SceneSegmentation result;
  result.plane.coefficients = chosen.plane;
  const float thr = options.plane_distance_threshold_m;
  int inliers = 0;
  for (int idx : grid.point_index) {
    if (std::abs(chosen.frame->Height(scene[idx].getVector3fMap())) <= thr) {
      ++inliers;
    }
  }
  result.plane.inlier_count = inliers;

  // A wall the table stands against is a second plane, perpendicular to the
  // table, whose inliers reach far above any object or below the table top.
  // Its strip just above the table top lies inside the table's hull and would
  // come out as a thin "object"; leave such walls out of the clustering. A
  // box face (also perpendicular, but short and never below the top) stays.
  std::vector<char> walls(grid.centroids->size(), 0);
  bool any_wall = false;
  for (size_t j = 0; j < cands.size(); ++j) {
    if (!IsWall(cands, best, j, [&](int v) {
          return Eigen::Vector3f((*grid.centroids)[v].getVector3fMap());
        })) {
      continue;
    }
    for (int v : cands[j].inliers) walls[v] = 1;
    any_wall = true;
  }
  const std::vector<VoxelCluster> clusters =
      ClusterVoxels(grid, *chosen.frame, options, any_wall ? &walls : nullptr);
  result.objects = internal::MergeFootprintOverlaps(
      MapToFullResolution(scene, grid, *chosen.frame, clusters, options),
      chosen.plane, kFootprintMergeOverlap, Halves(options), {},
      static_cast<std::size_t>(std::max(1, options.threads)));
  return result;
}

}  // namespace

StatusOr<SceneSegmentation> SegmentScene(const Cloud& scene,
                                         const SegmentationOptions& options) {
  // PCL and the allocator may throw; none of it may escape our API.
  try {
    const internal::ScopedCancel cancel(options.cancelled);
    return SegmentSceneImpl(scene, options);
  } catch (const internal::Cancelled&) {
    return Status(StatusCode::kDeadlineExceeded,
                  "segmentation cancelled (deadline passed)");
  } catch (const std::bad_alloc&) {
    return ResourceExhaustedError("out of memory while segmenting the scene");
  } catch (const std::exception& e) {
    return InternalError(std::string("segmentation failed: ") + e.what());
  }
}

}  // namespace mugshot
