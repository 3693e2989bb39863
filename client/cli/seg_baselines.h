// The segmenters PCL ships that a user would try instead of mugshot's, run
// by `mugshot eval --segmentation` on the same labelled frames (no server):
//   * kEuclidean: PCL's cluster-extraction tutorial: a 1 cm voxel grid,
//     RANSAC planes removed while 30 % of the points remain, Euclidean
//     clusters at 2 cm of at least 100 voxels;
//   * kLccp: LCCPSegmentation on SupervoxelClustering with the parameters
//     of PCL's LCCP example (voxels 7.5 mm, seeds 3 cm, concavity
//     tolerance 10 degrees), the convexity-based method published on the
//     Object Segmentation Database;
//   * kRegionGrowingRgb: RegionGrowingRGB, as PCL's colour region-growing
//     tutorial uses it (point colour threshold 6, region colour 5), on a
//     5 mm voxel grid (as the Euclidean baseline works on voxels) with
//     neighbours within 1 cm and regions of at least 50 voxels; no plane
//     is removed first, as in the tutorial.
// CLI-only: it uses PCL's segmentation module directly.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace mugshot::cli {

// An organized frame, row-major: xyz in metres (NaN = no return), colour.
struct FramePoints {
  int width = 0, height = 0;
  std::vector<float> xyz;      // 3 per point
  std::vector<uint8_t> rgb;    // 3 per point
};

enum class SegBaseline { kEuclidean, kLccp, kRegionGrowingRgb };
inline constexpr SegBaseline kSegBaselines[] = {
    SegBaseline::kEuclidean, SegBaseline::kLccp, SegBaseline::kRegionGrowingRgb};
std::string SegBaselineName(SegBaseline b);

// Segments of the frame (point indices into it, v * width + u), every
// segment the method returns (planes it keeps as segments included: the
// score takes each object's best segment). Never throws; an empty frame
// gives no segments.
std::vector<std::vector<int>> SegmentWithPcl(SegBaseline method,
                                             const FramePoints& frame);

}  // namespace mugshot::cli
