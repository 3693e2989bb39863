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

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <exception>
#include <limits>
#include <memory>
#include <unordered_map>

#include "planar.h"
#include <numeric>
#include <string>
#include <utility>
#include <vector>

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
        id = grid->table->FindOrInsert(PackKey(c.x(), c.y(), c.z()),
                                       static_cast<int>(sums.size()),
                                       &inserted);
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
};

// --- Candidates --------------------------------------------------------------

struct Candidate {
  Eigen::Vector4f plane;     // oriented, d >= 0
  std::vector<int> inliers;  // voxel ids
  long weight = 0;           // full-res points in the inlier voxels
  float facing = 0.0f;       // |cos| of normal vs. ray to the inlier centroid
  long supported = 0;        // full-res points of clusters standing on it
  std::unique_ptr<PlaneFrame> frame;
};

Eigen::Vector4f Orient(const Eigen::VectorXf& c) {
  Eigen::Vector4f plane(c[0], c[1], c[2], c[3]);
  const float norm = plane.head<3>().norm();
  if (norm > 0) plane /= norm;
  if (plane[3] < 0) plane = -plane;
  return plane;
}

// The plane's extent is the hull of its largest connected patch, not of all
// its inliers: the infinite table plane also grazes far things at table
// height (a strip of the back wall, the tops of boxes across the room), and a
// hull reaching them would let a whole distant wall count as "on the table".
// Connectivity is 8-neighbourhood on a kPatchCellM grid in plane coordinates.
constexpr float kPatchCellM = 0.03f;
std::vector<Eigen::Vector2f> LargestPatch(
    const std::vector<Eigen::Vector2f>& projected,
    const std::vector<int>& voxels, const Grid& grid) {
  if (projected.size() < 3) return projected;
  std::unordered_map<uint64_t, int> cell_id;
  std::vector<int> cell_of(projected.size());
  std::vector<std::pair<int64_t, int64_t>> cells;
  for (size_t i = 0; i < projected.size(); ++i) {
    const int64_t cx = static_cast<int64_t>(std::floor(projected[i].x() / kPatchCellM));
    const int64_t cy = static_cast<int64_t>(std::floor(projected[i].y() / kPatchCellM));
    const uint64_t key = (static_cast<uint64_t>(cx + (1 << 30)) << 32) |
                         static_cast<uint64_t>(cy + (1 << 30));
    auto it = cell_id.emplace(key, static_cast<int>(cells.size()));
    if (it.second) cells.emplace_back(cx, cy);
    cell_of[i] = it.first->second;
  }
  std::vector<int> parent(cells.size());
  for (size_t i = 0; i < parent.size(); ++i) parent[i] = static_cast<int>(i);
  auto find = [&](int i) {
    while (parent[i] != i) i = parent[i] = parent[parent[i]];
    return i;
  };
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
  std::vector<long> weight(cells.size(), 0);
  for (size_t i = 0; i < projected.size(); ++i) {
    weight[find(cell_of[i])] += grid.weight[voxels[i]];
  }
  const int best = static_cast<int>(
      std::max_element(weight.begin(), weight.end()) - weight.begin());
  std::vector<Eigen::Vector2f> out;
  out.reserve(projected.size());
  for (size_t i = 0; i < projected.size(); ++i) {
    if (find(cell_of[i]) == best) out.push_back(projected[i]);
  }
  return out;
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
    projected.reserve(inliers.size());
    for (int v : inliers) {
      projected.push_back(
          cand.frame->Project(grid.centroids->points[v].getVector3fMap()));
      taken[v] = 1;
    }
    cand.frame->BuildHull(LargestPatch(projected, inliers, grid));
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

int FindRoot(std::vector<int>& parent, int i) {
  while (parent[i] != i) i = parent[i] = parent[parent[i]];
  return i;
}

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
long SupportedWeight(const Grid& grid, const std::vector<Candidate>& cands,
                     size_t which, const SegmentationOptions& options) {
  std::vector<char> excluded(grid.centroids->size(), 0);
  for (size_t j = 0; j < cands.size(); ++j) {
    if (j == which) continue;
    for (int v : cands[j].inliers) excluded[v] = 1;
  }
  const float contact = options.min_object_height_m + kContactSlackM;
  long supported = 0;
  for (const auto& c :
       ClusterVoxels(grid, *cands[which].frame, options, &excluded)) {
    if (c.weight < options.min_cluster_points ||
        c.weight > options.max_cluster_points || c.min_height > contact) {
      continue;
    }
    supported += c.weight;
  }
  return supported;
}

// Picks the plane that objects stand on: a plane that supports clusters beats
// one that does not (a wall behind a table supports nothing once the table's
// own points are excluded); among equals, more points (full resolution, so
// nearer planes weigh more) and a plane facing the sensor win.
size_t ChooseCandidate(const Grid& grid, std::vector<Candidate>* cands,
                       const SegmentationOptions& options) {
  if (cands->size() == 1) return 0;
  size_t best = 0;
  bool best_supports = false;
  double best_score = -1;
  for (size_t i = 0; i < cands->size(); ++i) {
    Candidate& c = (*cands)[i];
    c.supported = SupportedWeight(grid, *cands, i, options);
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
  // Objects stand on the top surface: when a parallel plane nearer the
  // sensor (a table top above the floor) also supports objects, it wins even
  // though the floor has more points. Without this, a far view picks the
  // floor and the objects on the table are "too high" to be objects.
  if (best_supports) {
    const Eigen::Vector3f n_best = (*cands)[best].plane.head<3>();
    size_t top = best;
    for (size_t i = 0; i < cands->size(); ++i) {
      const Candidate& c = (*cands)[i];
      if (c.supported < options.min_cluster_points) continue;
      if (std::abs(c.plane.head<3>().dot(n_best)) < kParallelCos) continue;
      if (c.plane[3] < (*cands)[top].plane[3] - kTopSurfaceMarginM) top = i;
    }
    best = top;
  }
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

StatusOr<SceneSegmentation> SegmentSceneImpl(
    const Cloud& scene, const SegmentationOptions& options) {
  MUGSHOT_RETURN_IF_ERROR(ValidateOptions(options));
  if (scene.empty()) return InvalidArgumentError("scene cloud is empty");

  Grid grid;
  BuildGrid(scene, options.max_range_m, options.voxel_leaf_m, &grid);
  if (static_cast<long>(grid.point_index.size()) < options.min_cluster_points) {
    return InvalidArgumentError(
        "scene has " + std::to_string(grid.point_index.size()) +
        " finite points within " + std::to_string(options.max_range_m) +
        " m of the sensor, fewer than min_cluster_points (" +
        std::to_string(options.min_cluster_points) + ")");
  }

  std::vector<Candidate> cands = FitCandidates(grid, options);
  if (cands.empty()) return NotFoundError("no supporting plane found");
  const size_t best = ChooseCandidate(grid, &cands, options);
  const Candidate& chosen = cands[best];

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
    if (j == best) continue;
    const float cos_normals =
        std::abs(cands[j].plane.head<3>().dot(chosen.plane.head<3>()));
    if (cos_normals > kWallMaxCos) continue;
    float lo = std::numeric_limits<float>::max();
    float hi = std::numeric_limits<float>::lowest();
    for (int v : cands[j].inliers) {
      const float h =
          chosen.frame->Height((*grid.centroids)[v].getVector3fMap());
      lo = std::min(lo, h);
      hi = std::max(hi, h);
    }
    if (hi - lo < kWallMinSpanM && lo > -kWallBelowTopM) continue;
    for (int v : cands[j].inliers) walls[v] = 1;
    any_wall = true;
  }
  const std::vector<VoxelCluster> clusters = ClusterVoxels(
      grid, *chosen.frame, options, any_wall ? &walls : nullptr);
  result.objects =
      MapToFullResolution(scene, grid, *chosen.frame, clusters, options);
  return result;
}

}  // namespace

StatusOr<SceneSegmentation> SegmentScene(const Cloud& scene,
                                         const SegmentationOptions& options) {
  // PCL and the allocator may throw; none of it may escape our API.
  try {
    return SegmentSceneImpl(scene, options);
  } catch (const std::bad_alloc&) {
    return ResourceExhaustedError("out of memory while segmenting the scene");
  } catch (const std::exception& e) {
    return InternalError(std::string("segmentation failed: ") + e.what());
  }
}

}  // namespace mugshot
