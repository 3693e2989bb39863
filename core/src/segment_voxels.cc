// The voxel path of SegmentScene (segmentation_internal.h), for any cloud:
// candidate planes by PCL's RANSAC on a voxel grid (voxel_grid.h), the
// table among them (plane_candidates.h), objects as Euclidean clusters of
// the voxels above the table and inside its extent, mapped back to the
// full-resolution input.
//
// Why the work happens on voxels: a VGA frame has ~300k points, a 5 mm grid
// leaves ~10-70k, which makes RANSAC and clustering cheap, and it evens out
// the 1/r^2 density of a depth sensor so near clutter does not dominate the
// plane fit. Sizes and the final clusters are always counted and returned at
// full resolution.

#include <pcl/sample_consensus/ransac.h>
#include <pcl/sample_consensus/sac_model_plane.h>

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>
#include <numeric>
#include <unordered_map>
#include <utility>
#include <vector>

#include "cancel.h"
#include "plane_candidates.h"
#include "plane_frame.h"
#include "scene_refine.h"
#include "segmentation_internal.h"
#include "union_find.h"
#include "voxel_grid.h"

namespace mugshot {
namespace internal {
namespace {

// RANSAC hypotheses are scored on at most this many voxels (see
// FitCandidates).
constexpr size_t kRansacSampleVoxels = 4000;

// A plane's largest connected patch of inlier voxels and the patches that
// join it (ChooseTablePatches): projected[i] is an inlier voxel in plane
// coordinates, weight_of[i] the full-resolution points it stands for.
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

// One plane of the remaining voxels: RANSAC hypotheses scored on an even
// subsample of at most kRansacSampleVoxels of them, the inliers of the best
// one among all remaining voxels, its least-squares refinement and the
// refined plane's inliers. False when RANSAC finds nothing or fewer than
// three inliers remain.
bool FitPlane(const Grid& grid, const pcl::IndicesPtr& remaining,
              const SegmentationOptions& options, Eigen::VectorXf* refined_out,
              pcl::Indices* inliers_out) {
  Eigen::VectorXf& refined = *refined_out;
  pcl::Indices& inliers = *inliers_out;
  pcl::IndicesPtr sample(new pcl::Indices);
  const size_t stride = remaining->size() / kRansacSampleVoxels + 1;
  sample->reserve(remaining->size() / stride + 1);
  for (size_t i = 0; i < remaining->size(); i += stride) {
    sample->push_back((*remaining)[i]);
  }
  auto model = std::make_shared<pcl::SampleConsensusModelPlane<pcl::PointXYZ>>(
      grid.centroids, *sample, /*random=*/false);
  pcl::RandomSampleConsensus<pcl::PointXYZ> ransac(
      model, options.plane_distance_threshold_m);
  ransac.setMaxIterations(options.plane_max_iterations);
  // Serial: PCL's default (-1) runs an OpenMP team per call, which makes
  // the result depend on thread timing, oversubscribes the server's worker
  // pool, and trips ASan with a bad free inside libpcl_sample_consensus.
  ransac.setNumberOfThreads(0);
  if (!ransac.computeModel()) return false;
  Eigen::VectorXf coarse;
  ransac.getModelCoefficients(coarse);
  if (coarse.size() != 4) return false;
  model->setIndices(remaining);
  model->selectWithinDistance(coarse, options.plane_distance_threshold_m,
                              inliers);
  if (inliers.size() < 3) return false;
  model->optimizeModelCoefficients(inliers, coarse, refined);
  if (refined.size() != 4 || !refined.allFinite()) refined = coarse;
  model->selectWithinDistance(refined, options.plane_distance_threshold_m,
                              inliers);
  if (inliers.size() < 3) return false;
  return true;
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
    Eigen::VectorXf refined;
    pcl::Indices inliers;
    if (!FitPlane(grid, remaining, options, &refined, &inliers)) break;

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

// Whether p lies between the object heights above frame's plane and inside
// its extent; *height gets p's height either way.
bool AbovePlaneInside(const PlaneFrame& frame, const Eigen::Vector3f& p,
                      const SegmentationOptions& options, float* height) {
  const float h = frame.Height(p);
  *height = h;
  if (h < options.min_object_height_m || h > options.max_object_height_m) {
    return false;
  }
  return frame.Inside(frame.Project(p));
}

// One Euclidean cluster of voxels (ClusterVoxels).
struct VoxelCluster {
  std::vector<int> voxels;  // voxel ids
  long weight = 0;          // full-res points
  float min_height = std::numeric_limits<float>::infinity();
  float max_height = -std::numeric_limits<float>::infinity();
  Eigen::Vector2f lo = Eigen::Vector2f::Constant(
      std::numeric_limits<float>::infinity());  // plane-coordinate box
  Eigen::Vector2f hi = -lo;
};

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

}  // namespace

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

}  // namespace internal
}  // namespace mugshot
