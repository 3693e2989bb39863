// The organized path's plane stage (organized_planes.cc): the strided
// sample grid of a pinhole depth image and the candidate supporting planes
// fitted on it, FitCandidates of the voxel path with sample cells for
// voxels. Private to mugshot_core.
//
// Contract: pure functions of their arguments, safe to call concurrently
// on distinct data. Lengths in metres. Non-finite and out-of-range pixels
// are not samples.
#pragma once

#include <Eigen/Core>
#include <vector>

#include "mugshot/core/cloud.h"
#include "mugshot/core/segmentation.h"
#include "plane_candidates.h"

namespace mugshot {
namespace internal {

// The valid (finite, in range) pixels of every kSampleStride-th row and
// column, as a small grid of their own (BuildSamples).
struct Samples {
  int w = 0, h = 0;                 // grid size in samples
  std::vector<Eigen::Vector3f> pt;  // per cell; meaningful where ok
  std::vector<char> ok;             // per cell: a valid pixel
  std::vector<int> valid;           // cells with ok set, raster order
  double scale = 1.0;  // full-res valid points per valid sample (est.)
};

// Finite and within range in one comparison: a NaN coordinate makes the sum
// NaN and an infinite one makes it infinite, and both compare false.
inline bool InRange(const Point& p, float max_range_sq) {
  return p.x * p.x + p.y * p.y + p.z * p.z <= max_range_sq;
}

// Fills s (all but scale, which the caller sets) with the samples of a
// w x h organized scene; max_range: as SegmentationOptions::max_range_m.
void BuildSamples(const Cloud& scene, float max_range, Samples* s);

// FitCandidates on the samples: inliers are sample cells, weights are
// estimated full-res points (samples x Samples::scale). cand_of[cell] is
// the candidate whose inliers hold the cell, -1 for none.
std::vector<Candidate> FitCandidatesOrganized(
    const Cloud& scene, const Samples& s, long full_valid,
    const SegmentationOptions& options, std::vector<int>* cand_of);

}  // namespace internal
}  // namespace mugshot
