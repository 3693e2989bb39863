// The organized path's plane stage (organized_planes.h): whether a cloud is
// a pinhole depth image (PinholeFocalPx), its strided samples, and the
// candidate planes fitted on them with their patches.

#include "organized_planes.h"

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <random>
#include <utility>
#include <vector>

#include "plane_frame.h"
#include "plane_ransac.h"
#include "segmentation_internal.h"
#include "union_find.h"

namespace mugshot {
namespace internal {
namespace {

// Pinhole check (PinholeFocalPx): this share of the samples must reproject
// within kPinholeMaxResidualPx of their own pixel, and there must be at
// least kPinholeMinSamples of them.
constexpr double kPinholeMinShare = 0.99;
constexpr double kPinholeMaxResidualPx = 1.0;
constexpr long kPinholeMinSamples = 32;
// RANSAC's fixed seed: repeatable answers.
constexpr uint32_t kRansacSeed = 12345;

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
      JoinLowerRoot(parent, c, c + 1);
    }
    if (b + 1 < s.h && cand_of[c + s.w] == k && path_ok(c, 0, 1)) {
      JoinLowerRoot(parent, c, c + s.w);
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

}  // namespace

// PinholeFocalPx is true (non-zero) when the cloud is organized and its
// pixel (u, v) is where its point projects through some pinhole camera (fx,
// fy, cx, cy fitted by least squares on the samples). Only then are pixel
// neighbours also neighbours in space; anything else (points scattered into
// a grid, a cloud already moved to another frame) takes the voxel path.
double PinholeFocalPx(const Cloud& scene) {
  const int w = static_cast<int>(scene.width);
  const int h = static_cast<int>(scene.height);
  if (w < 2 || h < 2 || scene.size() != static_cast<size_t>(w) * h) {
    return 0.0;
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

}  // namespace internal
}  // namespace mugshot
