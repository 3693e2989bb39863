// Scene segmentation (SegmentScene): the supporting plane, and the objects
// standing on it as clusters of the full-resolution input. This file holds
// the public entry point, the option checks and the dispatch between two
// paths that make the same decisions on different data:
//
// - The organized path, for a pinhole depth image (PinholeFocalPx): plane
//   candidates by RANSAC on a strided pixel subsample (organized_planes.cc,
//   plane_ransac.cc), objects as connected components of the pixel grid
//   (segment_organized.cc), then footprint merges, crease splits and
//   occlusion joins (scene_refine.h, crease_split.h, occlusion_join.h).
//   When it finds nothing, the voxel path decides.
// - The voxel path, for any other cloud: plane candidates by PCL's RANSAC on
//   a voxel grid (voxel_grid.cc), objects as Euclidean clusters of the
//   voxels above the table mapped back to full resolution
//   (segment_voxels.cc), then footprint merges.
//
// Both choose the table among their candidates by the same rules
// (plane_candidates.cc) on the same plane geometry (plane_frame.cc);
// constants they share are in segmentation_internal.h.

#include "mugshot/core/segmentation.h"

#include <algorithm>
#include <cmath>
#include <exception>
#include <iterator>
#include <new>
#include <string>
#include <utility>
#include <vector>

#include "cancel.h"
#include "crease_split.h"
#include "occlusion_join.h"
#include "scene_refine.h"
#include "segmentation_internal.h"

namespace mugshot {
namespace internal {

Status TooFewPoints(long finite, const SegmentationOptions& options) {
  return InvalidArgumentError(
      "scene has " + std::to_string(finite) + " finite points within " +
      std::to_string(options.max_range_m) +
      " m of the sensor, fewer than min_cluster_points (" +
      std::to_string(options.min_cluster_points) + ")");
}

}  // namespace internal

namespace {

// The focal length SegmentationOptions::min_cluster_points is meant for
// (Kinect v1 VGA), and the fewest points a scaled limit may ask for.
constexpr double kReferenceFocalPx = 525.0;
constexpr int kMinClusterPointsFloor = 40;
// A footprint overlap no two clusters reach: MergeFootprintOverlaps then
// merges only by its halves rule.
constexpr float kNeverFootprintMerge = 2.0f;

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

// scaled: options with min_cluster_points for this camera's resolution;
// the voxel fallback, which does not know it, takes `options`.
StatusOr<SceneSegmentation> SegmentImage(const Cloud& scene,
                                         const SegmentationOptions& scaled,
                                         const SegmentationOptions& options) {
  {
    std::vector<ObjectCluster> fragments;
    StatusOr<SceneSegmentation> r = internal::SegmentOrganized(
        scene, scaled, options.min_cluster_points, &fragments);
    internal::CheckCancel();
    if (r.ok() && !(r->objects.empty() && fragments.empty())) {
      internal::Fragments f;
      f.first = r->objects.size();
      f.min_group_points = static_cast<size_t>(scaled.min_cluster_points);
      r->objects.insert(r->objects.end(),
                        std::make_move_iterator(fragments.begin()),
                        std::make_move_iterator(fragments.end()));
      r->objects = internal::MergeFootprintOverlaps(
          std::move(r->objects), r->plane.coefficients,
          internal::kFootprintMergeOverlap, internal::Halves(options), f,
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
            std::move(r->objects), r->plane.coefficients, kNeverFootprintMerge,
            internal::Halves(options), {},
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
  return internal::SegmentVoxels(scene, options);
}

StatusOr<SceneSegmentation> SegmentSceneImpl(
    const Cloud& scene, const SegmentationOptions& options) {
  MUGSHOT_RETURN_IF_ERROR(ValidateOptions(options));
  if (scene.empty()) return InvalidArgumentError("scene cloud is empty");

  const double focal_px = internal::PinholeFocalPx(scene);
  if (focal_px > 0.0) {
    // min_cluster_points suits a Kinect-class VGA camera (f ~ 525 px); a
    // camera of another resolution sees the same object in (f / 525)^2 as
    // many pixels, so with the VGA limit a QVGA frame would lose every
    // small mug, and a 1280 x 720 one keep noise specks a VGA frame drops.
    // Only objects that stand on the table get the lower limit: a fragment
    // that does not reach down to it keeps the full one.
    SegmentationOptions scaled = options;
    const double ratio = focal_px / kReferenceFocalPx;
    scaled.min_cluster_points = static_cast<int>(std::max<double>(
        std::min(options.min_cluster_points, kMinClusterPointsFloor),
        std::round(options.min_cluster_points * ratio * ratio)));
    return SegmentImage(scene, scaled, options);
  }
  return internal::SegmentVoxels(scene, options);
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
