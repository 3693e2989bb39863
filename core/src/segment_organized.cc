// The organized path of SegmentScene (segmentation_internal.h), for a
// pinhole depth image. A depth image back-projected through a pinhole
// camera keeps neighbouring surface points in neighbouring pixels, so the
// voxel hash is not needed: the candidate planes are fitted and scored on
// a strided pixel subsample (organized_planes.h), and the objects are
// connected components of the pixel grid (ClusterGrid). The decisions are
// the voxel path's (same candidates, walls, choice, floating fragments,
// flat residue, full-resolution sizes); only where they are computed
// differs. Per VGA frame: one pass over the pixels for the plane's inliers
// and the object mask, union-find over the mask, everything else on the
// ~15-19k samples.

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <numeric>
#include <utility>
#include <vector>

#include "cancel.h"
#include "organized_planes.h"
#include "parallel.h"
#include "plane_candidates.h"
#include "plane_frame.h"
#include "scene_refine.h"
#include "segmentation_internal.h"
#include "union_find.h"
#include "voxel_grid.h"

namespace mugshot {
namespace internal {
namespace {

// Cluster tolerance of the sampled support estimate, in pixel tolerances
// (see SupportedWeightOrganized).
constexpr float kSupportToleranceFactor = 3.0f;
// Noise-adaptive object cut (MaskPixels): residuals within kNoiseBandM
// of the plane, every kNoiseStride-th pixel (~24k of a VGA frame), cut at
// kNoiseCutSigmas sigma (a Gaussian tail beyond 3.5 sigma is 2.3e-4 of the
// table: isolated points far sparser than the clustering tolerance).
constexpr float kNoiseBandM = 0.04f;
constexpr int kNoiseStride = 13;
constexpr float kNoiseCutSigmas = 3.5f;
// Noise-adaptive cluster tolerance (ClusterOptions): kTolSigmas sigma at
// the objects' median range, at most kMaxNoiseToleranceM.
constexpr float kTolSigmas = 3.0f;
constexpr float kMaxNoiseToleranceM = 0.03f;
// A piece below min_cluster_points that stands on the table is kept aside
// as a fragment (internal::Fragments) when it has at least this share of
// the limit, and at least kMinFragmentPoints: at 1.4-2 m a small mug splits
// into halves of 120-145 points each (150 is the VGA limit), and a half
// that alone would be dropped completes the other.
constexpr double kFragmentShare = 0.25;
constexpr long kMinFragmentPoints = 20;

// One connected component of the pixel (or sample) grid.
struct PixelCluster {
  long points = 0;  // grid cells
  float min_height = std::numeric_limits<float>::infinity();
  float max_height = -std::numeric_limits<float>::infinity();
  Eigen::Vector2f lo = Eigen::Vector2f::Constant(
      std::numeric_limits<float>::infinity());  // plane-coordinate box
  Eigen::Vector2f hi = -lo;
};

// ClusterGrid's first pass: each cell of `cells` (raster order) joins the
// previous mask cell of its row and of its column and its two upper
// diagonal neighbours that lie within sqrt(tol_sq) of it. parent: the w-wide
// label image, -1 everywhere on entry; on return a union-find forest over
// `cells` (union_find.h).
template <typename PointAt>
void JoinGridNeighbours(int w, const std::vector<int>& cells, const PointAt& at,
                        float tol_sq, int* parent) {
  // Roots are the smallest index of their component, so every parent
  // precedes its child in raster order. parent[j] >= 0 marks the cells
  // already visited, i.e. the masked ones before the current cell.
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
      JoinLowerRoot(parent, i, j);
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
}

// ClusterGrid's second pass: the components of the forest in `label`,
// numbered in raster order of their roots, with their sizes, heights and
// plane-coordinate boxes. On return (*label)[i] is cell i's component.
template <typename PointAt>
std::vector<PixelCluster> NumberComponents(const std::vector<int>& cells,
                                           const PointAt& at,
                                           const PlaneFrame& frame,
                                           std::vector<int>* label) {
  const int* parent = label->data();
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
  return comps;
}

// ClusterGrid's third pass: a union-find forest over the components
// (comp[i]: cell i's), joining those whose outlines come within the
// tolerance and each floating component to the nearest other one within
// kAttachTolerances tolerances.
template <typename PointAt>
std::vector<int> AttachComponents(int w, int h, const std::vector<int>& cells,
                                  const PointAt& at,
                                  const std::vector<PixelCluster>& comps,
                                  const std::vector<int>& comp,
                                  const SegmentationOptions& options) {
  const float tol = options.cluster_tolerance_m;
  const float tol_sq = tol * tol;
  const int nc = static_cast<int>(comps.size());
  std::vector<int> merged(nc);
  std::iota(merged.begin(), merged.end(), 0);
  const float contact = options.min_object_height_m + kContactSlackM;
  // Outline points of different components within the tolerance join them
  // too (a mug's handle and body, whose nearest points are not row or
  // column neighbours), as Euclidean clustering would.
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
  return merged;
}

// ClusterGrid's last pass: the components merged as `merged` says, flat
// residue dropped. Returns the clusters; (*label)[i] becomes cell i's
// cluster, or -1 for residue.
std::vector<PixelCluster> FinishClusters(const std::vector<int>& cells,
                                         const std::vector<PixelCluster>& comps,
                                         std::vector<int> merged,
                                         std::vector<int>* label) {
  const int nc = static_cast<int>(comps.size());
  std::vector<int>& comp = *label;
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
  JoinGridNeighbours(w, cells, at, tol_sq, label->data());
  const std::vector<PixelCluster> comps =
      NumberComponents(cells, at, frame, label);
  std::vector<int> merged =
      AttachComponents(w, h, cells, at, comps, *label, options);
  return FinishClusters(cells, comps, std::move(merged), label);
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
  // ~20 samples) would break into specks below min_cluster_points, its
  // table would "support" nothing and the floor would win. This is only
  // the support estimate; the objects themselves are clustered at full
  // resolution.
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

// SegmentOrganized's first pass: the samples of `scene` and the candidate
// planes fitted on them (cand_of: as FitCandidatesOrganized's). Errors: too
// few valid points, kNotFound when no plane is found.
Status FitOrganized(const Cloud& scene, const SegmentationOptions& options,
                    Samples* samples, std::vector<int>* cand_of,
                    std::vector<Candidate>* candidates) {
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
  Samples& s = *samples;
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
  std::vector<Candidate>& cands = *candidates;
  cands = FitCandidatesOrganized(scene, s, estimate, options, cand_of);
  if (cands.empty()) {
    if (!counted) {
      const long valid = count_valid();
      if (valid < options.min_cluster_points) {
        return TooFewPoints(valid, options);
      }
    }
    return NotFoundError("no supporting plane found");
  }
  return OkStatus();
}

// The walls next to the chosen table (IsWall), as a test of a pixel: the
// organized path's counterpart of the wall voxels SegmentVoxels leaves out.
// A pixel belongs to a wall when it would be among the wall candidate's
// inliers: within the threshold of its plane and of no plane fitted before
// it. Refers to cands, which must outlive it.
class WallTest {
 public:
  WallTest(const std::vector<Candidate>& cands, size_t best, const Samples& s,
           float thr)
      : cands_(cands), thr_(thr) {
    for (size_t j = 0; j < cands.size(); ++j) {
      if (IsWall(cands, best, j, [&](int c) { return s.pt[c]; })) {
        walls_.push_back(j);
      }
    }
  }

  // True when there is no wall: no pixel is on one.
  bool empty() const { return walls_.empty(); }

  bool operator()(const Eigen::Vector3f& p) const {
    for (size_t j : walls_) {
      auto near = [&](size_t k) {
        return std::abs(cands_[k].plane.head<3>().dot(p) +
                        cands_[k].plane[3]) <= thr_;
      };
      if (!near(j)) continue;
      bool earlier = false;
      for (size_t k = 0; k < j && !earlier; ++k) earlier = near(k);
      if (!earlier) return true;
    }
    return false;
  }

 private:
  const std::vector<Candidate>& cands_;
  float thr_;
  std::vector<size_t> walls_;
};

// What SegmentOrganized's pass over every pixel (MaskPixels) finds.
struct Mask {
  std::vector<int> cells;  // object pixels (above the cut, inside, no wall)
  int inliers = 0;         // pixels within the threshold of the table plane
  long valid = 0;          // finite pixels within range
  float max_cut = 0.0f;    // the highest object cut applied, in metres
};

// The object mask of the table `plane` (frame: its extent): the valid
// pixels between the noise-adaptive cut and max_object_height_m above it,
// inside its extent and on no wall, and the pixel counts.
Mask MaskPixels(const Cloud& scene, const SegmentationOptions& options,
                const Eigen::Vector4f& plane, const PlaneFrame& frame,
                const WallTest& on_wall, const DepthNoise& noise) {
  const int h = static_cast<int>(scene.height);
  const size_t n = scene.size();
  const float max_range_sq = options.max_range_m * options.max_range_m;
  const float thr = options.plane_distance_threshold_m;
  const Eigen::Vector3f normal = plane.head<3>();
  const float offset = plane[3];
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
          if (!on_wall.empty() && on_wall(p)) continue;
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
  Mask mask;
  mask.cells = std::move(cells);
  mask.inliers = inliers;
  mask.valid = valid;
  mask.max_cut = max_cut;
  return mask;
}

// The options SegmentOrganized clusters the mask with.
SegmentationOptions ClusterOptions(const Cloud& scene,
                                   const SegmentationOptions& options,
                                   const Mask& mask, const DepthNoise& noise) {
  // A component "touches" the table when it reaches down to the cut in use.
  SegmentationOptions cluster_options = options;
  cluster_options.min_object_height_m = mask.max_cut;
  // Neighbouring pixels of one surface differ by about sqrt(2) sigma in
  // depth; where kTolSigmas sigma at the objects' median range exceeds the
  // tolerance, the noise alone would split thin parts (a mug's rim and
  // silhouette), so the tolerance grows with it.
  if (noise.samples > 0 && !mask.cells.empty()) {
    std::vector<float> ranges;
    for (size_t k = 0; k < mask.cells.size(); k += 16) {
      ranges.push_back(scene.points[mask.cells[k]].getVector3fMap().norm());
    }
    auto mid = ranges.begin() + static_cast<std::ptrdiff_t>(ranges.size() / 2);
    std::nth_element(ranges.begin(), mid, ranges.end());
    cluster_options.cluster_tolerance_m =
        std::max(options.cluster_tolerance_m,
                 std::min(kMaxNoiseToleranceM, kTolSigmas * noise.Sigma(*mid)));
  }
  return cluster_options;
}

// A cluster only the scaled limit lets through whose footprint box comes
// within the floating fragments' reach (kAttachTolerances) of a full-size
// cluster's is a piece of it (a box's side face seen edge-on, its rows
// too far apart to join the front face), not an object of its own.
// host[c] is cluster c's full-size cluster, or -1; tolerance: the
// clusters' own.
std::vector<int> HostsOf(const std::vector<PixelCluster>& clusters,
                         const SegmentationOptions& options, float tolerance,
                         long full_min) {
  auto host_of = [&](size_t c) -> int {
    const PixelCluster& pc = clusters[c];
    const Eigen::Vector2f eps =
        Eigen::Vector2f::Constant(kAttachTolerances * tolerance);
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
  return host;
}

// An empty object cluster of `scene`, with room for `size` points.
ObjectCluster NewCluster(const Cloud& scene, long size) {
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
}

// SegmentOrganized's last pass: the clusters that are objects into
// result->objects (largest first), the fragments into *fragments (if not
// null), the pieces with their hosts. label: ClusterGrid's, over `cells`;
// tolerance and max_cut: the cluster options' tolerance and height cut.
void CollectObjects(const Cloud& scene, const SegmentationOptions& options,
                    long floating_min_points, const std::vector<int>& cells,
                    const std::vector<int>& label,
                    const std::vector<PixelCluster>& clusters, float tolerance,
                    float max_cut, SceneSegmentation* result,
                    std::vector<ObjectCluster>* fragments) {
  std::vector<int> slot(clusters.size(), -1);
  const float contact = max_cut + kContactSlackM;
  const long full_min =
      std::max<long>(floating_min_points, options.min_cluster_points);
  const std::vector<int> host = HostsOf(clusters, options, tolerance, full_min);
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
        pieces.push_back(NewCluster(scene, size));
      }
      continue;
    }
    slot[c] = static_cast<int>(result->objects.size());
    result->objects.push_back(NewCluster(scene, size));
  }
  // Pieces go with their host (which was kept: it is full size).
  for (size_t c = 0; c < clusters.size(); ++c) {
    if (host[c] >= 0) slot[c] = slot[host[c]];
  }
  for (const int i : cells) {
    if (label[i] < 0 || slot[label[i]] == -1) continue;
    const int sl = slot[label[i]];
    ObjectCluster& obj =
        sl >= 0 ? result->objects[sl] : pieces[static_cast<size_t>(-2 - sl)];
    obj.indices.push_back(i);
    obj.cloud->points.push_back(scene.points[i]);
  }
  for (ObjectCluster& obj : result->objects) {
    obj.cloud->width = static_cast<uint32_t>(obj.cloud->points.size());
  }
  for (ObjectCluster& obj : pieces) {
    obj.cloud->width = static_cast<uint32_t>(obj.cloud->points.size());
  }
  if (fragments != nullptr) *fragments = std::move(pieces);
  std::sort(result->objects.begin(), result->objects.end(),
            [](const ObjectCluster& a, const ObjectCluster& b) {
              if (a.indices.size() != b.indices.size()) {
                return a.indices.size() > b.indices.size();
              }
              return a.indices.front() < b.indices.front();
            });
}

}  // namespace

// The passes above, in order: samples and candidates, the table, its walls,
// the object mask, its clusters, the objects.
StatusOr<SceneSegmentation> SegmentOrganized(
    const Cloud& scene, const SegmentationOptions& options,
    long floating_min_points, std::vector<ObjectCluster>* fragments) {
  const int w = static_cast<int>(scene.width);
  const int h = static_cast<int>(scene.height);
  Samples s;
  std::vector<int> cand_of;
  std::vector<Candidate> cands;
  MUGSHOT_RETURN_IF_ERROR(FitOrganized(scene, options, &s, &cand_of, &cands));
  const size_t best = ChooseCandidate(&cands, options, [&](size_t i) {
    return SupportedWeightOrganized(s, cand_of, cands, i, options);
  });
  const Candidate& chosen = cands[best];
  PlaneFrame& frame = *cands[best].frame;
  if (!chosen.joined_extent.empty()) frame.BuildHull(chosen.joined_extent);
  // 2 cm cells (at most 64k): the per-pixel hull test below is mostly one
  // look-up.
  frame.BuildRaster(0.02f, 1 << 16);

  // Walls, as in SegmentVoxels.
  const WallTest on_wall(cands, best, s, options.plane_distance_threshold_m);

  SceneSegmentation result;
  result.plane.coefficients = chosen.plane;
  // The "above the table" cut follows the sensor's own noise, measured on
  // this frame's table: max(min_object_height_m, kNoiseCutSigmas * sigma(r)
  // * |cos(ray, normal)|) at range r. On a Kinect v1 at <= 1.2 m that is the
  // fixed 8 mm; on a noisier camera it keeps the table's noise tail from
  // forming a table-sized "object" (internal::FitPlaneNoise, scene_refine.h).
  const internal::DepthNoise noise = internal::FitPlaneNoise(
      scene, chosen.plane, kNoiseBandM, options.max_range_m, kNoiseStride);
  const Mask mask =
      MaskPixels(scene, options, chosen.plane, frame, on_wall, noise);
  if (mask.valid < options.min_cluster_points) {
    return TooFewPoints(mask.valid, options);
  }
  result.plane.inlier_count = mask.inliers;

  std::vector<int> label;
  const SegmentationOptions cluster_options =
      ClusterOptions(scene, options, mask, noise);
  const std::vector<PixelCluster> clusters = ClusterGrid(
      w, h, mask.cells,
      [&](int i) -> Eigen::Vector3f {
        return scene.points[i].getVector3fMap();
      },
      frame, cluster_options, &label);
  CollectObjects(scene, options, floating_min_points, mask.cells, label,
                 clusters, cluster_options.cluster_tolerance_m, mask.max_cut,
                 &result, fragments);
  return result;
}

}  // namespace internal
}  // namespace mugshot
