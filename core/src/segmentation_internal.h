// What the files of SegmentScene share (segmentation.cc names them all):
// the constants more than one of them applies, the footprint merge rule
// both paths end with, and the entry points of the voxel path and the
// organized path that segmentation.cc dispatches to. Private to
// mugshot_core.
#pragma once

#include <cmath>
#include <vector>

#include "mugshot/core/cloud.h"
#include "mugshot/core/segmentation.h"
#include "mugshot/core/status.h"
#include "scene_refine.h"

namespace mugshot {
namespace internal {

// How many planes are fitted (extract, remove inliers, repeat) before the
// best supporting plane is chosen (FitCandidates, FitCandidatesOrganized).
// Tables usually come first or second, after a floor or wall at most; more
// candidates cost time without changing picks.
constexpr int kMaxPlaneCandidates = 4;
// A later plane must hold at least this share of the first one's points to be
// a candidate; smaller ones are box faces and clutter.
constexpr float kMinCandidateShare = 0.1f;
// Connectivity of a plane's inliers into patches (LargestPatch,
// LargestPatchOrganized; why the extent is made of patches, see
// ChooseTablePatches): 8-neighbourhood on a grid of this cell in plane
// coordinates.
constexpr float kPatchCellM = 0.03f;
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
// Pixel stride of the organized path's subsample for plane fitting and
// candidate scoring: every 4th pixel of every 4th row. It stands in for
// the voxel grid: at 0.5-2 m a sample covers 4-15 mm, the scale of the
// 5 mm voxels.
constexpr int kSampleStride = 4;
// Two clusters standing on the same footprint (convex hulls on the plane
// overlapping by half the smaller one) are one object
// (MergeFootprintOverlaps, scene_refine.h).
constexpr float kFootprintMergeOverlap = 0.5f;

// The two halves of a mug seen from above (HalvesRule, scene_refine.h):
// their footprints within one cluster tolerance.
inline HalvesRule Halves(const SegmentationOptions& options) {
  HalvesRule rule;
  rule.touch_gap_m = options.cluster_tolerance_m;
  return rule;
}

// Whether all three coordinates of p are finite.
inline bool IsFinite(const Point& p) {
  return std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z);
}

// The kInvalidArgument error for a scene with only `finite` usable points.
Status TooFewPoints(long finite, const SegmentationOptions& options);

// The organized path's test (organized_planes.cc): the focal length
// (pixels, geometric mean of fx and fy) when the cloud is a pinhole depth
// image, else 0.
double PinholeFocalPx(const Cloud& scene);

// The voxel path (segment_voxels.cc): SegmentScene on a voxel grid, for
// any cloud. Options must be valid (segmentation.cc checks them).
StatusOr<SceneSegmentation> SegmentVoxels(const Cloud& scene,
                                          const SegmentationOptions& options);

// The organized path (segment_organized.cc), for a pinhole depth image
// (PinholeFocalPx > 0). floating_min_points: the size limit of a cluster
// that does not reach down to the table (a fragment: the top face of a box
// seen edge-on, noise); options.min_cluster_points is that of one standing
// on it. fragments (may be null) receives the clusters below the size
// limit that stand on the table (Fragments), in cluster order.
StatusOr<SceneSegmentation> SegmentOrganized(
    const Cloud& scene, const SegmentationOptions& options,
    long floating_min_points, std::vector<ObjectCluster>* fragments);

}  // namespace internal
}  // namespace mugshot
