// Scene segmentation: the supporting plane and the objects standing on it.
#pragma once

#include <Eigen/Core>
#include <functional>
#include <vector>

#include "mugshot/core/cloud.h"
#include "mugshot/core/status.h"

namespace mugshot {

// A plane n.x + d = 0 with |n| = 1, oriented so that the sensor (the origin)
// lies on the positive side: d > 0. "Above the plane" means positive signed
// distance n.x + d, i.e. towards the sensor.
struct Plane {
  Eigen::Vector4f coefficients = Eigen::Vector4f::Zero();
  int inlier_count = 0;
};

// Tuning of SegmentScene. Lengths in metres. The defaults suit Kinect-class
// sensors at 0.5-2 m.
struct SegmentationOptions {
  // Leaf of the voxel grid used for plane fitting and clustering (0 = none).
  float voxel_leaf_m = 0.005f;
  // Points farther than this from the sensor are ignored (walls, far floor).
  float max_range_m = 3.0f;
  float plane_distance_threshold_m = 0.01f;
  int plane_max_iterations = 500;
  // Object points lie between these heights above the plane.
  float min_object_height_m = 0.008f;
  float max_object_height_m = 0.6f;
  float cluster_tolerance_m = 0.015f;
  // Cluster size limits, counted in full-resolution input points.
  int min_cluster_points = 150;
  int max_cluster_points = 250000;
  // Threads SegmentScene may use for its per-pixel and per-cluster passes:
  // the calling thread plus threads - 1 short-lived helpers (values below 1
  // mean 1). The result is the same for any count.
  int threads = 1;
  // Optional cancellation hook (e.g. "the request's deadline has passed"),
  // polled by SegmentScene between its passes and inside its long loops, on
  // the calling thread only (helper threads never call it). Once it returns
  // true the call stops with kDeadlineExceeded. Empty = never cancelled.
  // Must be cheap. It changes no result, so it is no part of any
  // fingerprint.
  std::function<bool()> cancelled;
};

// One object standing on the plane.
// indices: positions in the *input* cloud (full resolution, so an organized
// input's index is v * width + u). cloud: those points, finite only.
struct ObjectCluster {
  std::vector<int> indices;
  Cloud::Ptr cloud;
};

struct SceneSegmentation {
  Plane plane;
  // Every object cluster found, largest (most points) first.
  std::vector<ObjectCluster> objects;
};

// Finds the dominant supporting plane with RANSAC and every cluster above it
// and inside its extent.
// Two implementations, same decisions: an organized cloud that is a pinhole
// depth image (every point projects back to its own pixel; what mugshotd
// decodes from a depth frame) is segmented on its pixel grid: planes fitted
// on every 4th pixel of every 4th row, objects as connected components of
// the pixel grid (neighbours joined when within cluster_tolerance_m, across
// NaN / background gaps along rows and columns); voxel_leaf_m is not used.
// Any other cloud (unorganized, or organized but not a pinhole image) takes
// the voxel path: RANSAC and Euclidean clustering on a voxel_leaf_m grid.
// Both count and return clusters at full resolution.
// Errors: kInvalidArgument if the cloud is empty or has fewer than
// min_cluster_points finite points; kNotFound if no plane is found;
// kDeadlineExceeded once options.cancelled says so. A plane
// with no objects on it is not an error: objects is then empty.
// Thread-safe: each call uses its own PCL estimators.
StatusOr<SceneSegmentation> SegmentScene(const Cloud& scene,
                                         const SegmentationOptions& options);

// A pre-segmented cluster (a mask, a crop, another program's segmentation)
// without its flying pixels and the background behind it. First the
// points far sparser than the cluster's median neighbourhood go
// (internal::WithoutFlyingPixels in flying_pixels.h, cells of half
// options.cluster_tolerance_m): the mixed depths a sensor returns at a
// silhouette, which trail behind the object. Then the points of its
// connected components (joined within options.cluster_tolerance_m, the
// scene segmentation's own join distance) but those lying wholly behind its
// largest one (internal::WithoutBackground in cluster_filter.h). Real masks
// bleed across the silhouette onto the wall or table behind it, and those
// points would otherwise set the object's size and shape. Returns the kept
// points (finite, input order) and, when `indices` is given, their
// positions in `cluster`. Empty or all-NaN input gives an empty cloud. Cost
// O(points) whatever their distribution. Thread-safe.
Cloud::Ptr DropBackground(const Cloud& cluster,
                         const SegmentationOptions& options,
                         std::vector<int>* indices = nullptr);

}  // namespace mugshot
