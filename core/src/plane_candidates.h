// The candidate supporting planes both segmentation paths fit, and the
// choice among them that both make: which candidate is the table (the
// plane objects stand on), which are walls next to it, and which of a
// plane's connected patches make up its extent. The paths differ only in
// what they fit and count on (voxels in segment_voxels.cc, pixel samples
// in organized_planes.cc). Private to mugshot_core.
//
// Contract: pure functions of their arguments, safe to call concurrently
// on distinct data. Lengths in metres, weights in full-resolution points.
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <cstddef>
#include <functional>
#include <memory>
#include <vector>

#include "mugshot/core/segmentation.h"
#include "plane_frame.h"
#include "segmentation_internal.h"

namespace mugshot {
namespace internal {

// What stands on a candidate plane (see ChooseCandidate).
struct Support {
  long supported = 0;  // full-res points of clusters reaching the plane
  long hosted = 0;     // ... of every cluster above it, inside its extent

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

// One candidate supporting plane (FitCandidates, FitCandidatesOrganized).
// Its inliers are voxel ids on the voxel path and sample cells on the
// organized path, where weight is estimated from the samples.
struct Candidate {
  Eigen::Vector4f plane;     // oriented, d >= 0
  std::vector<int> inliers;  // voxel ids or sample cells
  long weight = 0;           // full-res points of the inliers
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
// spanning a wall's height or reaching below the table top. point_of(inlier)
// is that inlier's position.
bool IsWall(const std::vector<Candidate>& cands, size_t best, size_t j,
            const std::function<Eigen::Vector3f(int)>& point_of);

// Points of a plane's largest connected patch, and of the patches near it.
struct Patches {
  std::vector<Eigen::Vector2f> largest;  // plane coordinates
  std::vector<Eigen::Vector2f> joined;   // empty when nothing joins
};

// The tail of LargestPatch and LargestPatchOrganized: point i (of n, in
// patch[i], at plane coordinates point(i)) goes to `largest` when its patch is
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

// The plane of RANSAC's (or a refit's) coefficients c, normalised and
// oriented so that the sensor lies above it (d >= 0).
Eigen::Vector4f Orient(const Eigen::VectorXf& c);

// Which of a plane's connected patches make up its extent (why, see
// plane_candidates.cc): keep[i] for each patch, given its points in plane
// coordinates and the full-res points it stands for (null weights: one per
// point).
std::vector<char> ChooseTablePatches(
    const std::vector<std::vector<Eigen::Vector2d>>& points,
    const std::vector<long>* weights = nullptr);

// Picks the plane that objects stand on, and records in each candidate its
// Support (supported, hosted). supported_weight(i): the Support of candidate
// i, from the clusters above it (SupportedWeight, or its organized-frame
// estimate SupportedWeightOrganized). Returns the chosen candidate's index.
size_t ChooseCandidate(std::vector<Candidate>* cands,
                       const SegmentationOptions& options,
                       const std::function<Support(size_t)>& supported_weight);

}  // namespace internal
}  // namespace mugshot
