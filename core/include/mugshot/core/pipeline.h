// End-to-end recognition: cloud in, recognised objects out.
#pragma once

#include <Eigen/Core>
#include <functional>
#include <optional>
#include <vector>

#include "mugshot/core/classifier.h"
#include "mugshot/core/cloud.h"
#include "mugshot/core/descriptors.h"
#include "mugshot/core/segmentation.h"
#include "mugshot/core/status.h"

namespace mugshot {

struct PipelineOptions {
  SegmentationOptions segmentation;
  DescriptorOptions descriptors;
  ClassifyOptions classify;
  int max_objects = 16;  // largest clusters first; 0 = no limit
  // Threads RecognizeScene may use for the segmentation's passes (it raises
  // segmentation.threads to this) and the clusters' descriptors and
  // matching: the calling thread plus threads - 1 short-lived helpers
  // (values < 1 count as 1). The result does not depend on it. A server
  // lends its idle workers' share here; on a busy one 1 avoids
  // oversubscribing the cores.
  int threads = 1;
  // Optional cancellation hook (e.g. "the request's deadline has passed"),
  // polled by RecognizeScene inside the segmentation (it becomes
  // segmentation.cancelled when that is empty), after it, and before each
  // cluster the calling thread takes (helper threads never call it; clusters they
  // are describing finish); once it returns true the call stops with
  // kDeadlineExceeded and no partial result. Empty = never cancelled. Must
  // be cheap; it is only called on the thread that called RecognizeScene.
  std::function<bool()> cancelled;
};

// Axis-aligned box in the camera frame, metres.
struct CameraBox {
  Eigen::Vector3f min = Eigen::Vector3f::Zero();
  Eigen::Vector3f max = Eigen::Vector3f::Zero();
};
// Oriented box in the plane frame: centre on the plane (metres, camera
// coordinates), yaw of the major side about the plane normal (radians), and
// extents major, minor, height (metres).
struct PlaneBox {
  Eigen::Vector3f base_center = Eigen::Vector3f::Zero();
  float yaw_rad = 0.0f;
  Eigen::Vector3f extents = Eigen::Vector3f::Zero();
};

struct ObjectResult {
  Recognition recognition;
  ViewDescriptor descriptor;
  std::vector<int> indices;  // into the input cloud
  CameraBox camera_box;
  PlaneBox plane_box;
};

// Wall-clock milliseconds per stage. When clusters run on several threads
// (PipelineOptions::threads), their section's wall time is split between
// descriptors and matching in proportion to the threads' time in each.
struct Timings {
  double segmentation_ms = 0.0;
  double descriptors_ms = 0.0;
  double matching_ms = 0.0;
  double total_ms = 0.0;
};

struct SceneResult {
  std::optional<Plane> plane;
  std::vector<ObjectResult> objects;  // largest first
  Timings timings;
};

enum class InputKind { kScene, kCluster };

// Organized clouds are scenes. An unorganized cloud is a scene when RANSAC
// finds a plane holding a large share of its points with clusters above it,
// otherwise a single cluster.
InputKind DetectInputKind(const Cloud& cloud);

// Segments a scene and classifies every object. An empty scene (a plane with
// nothing on it) gives zero objects, not an error.
StatusOr<SceneResult> RecognizeScene(const Cloud& scene, const ModelSet& models,
                                     const PipelineOptions& options);

// Classifies one pre-segmented cluster; plane optional (see descriptors.h).
// The cluster without the background behind it (DropBackground,
// segmentation.h) is the object: its points are the result's indices and
// its descriptors are classified; mask bleed onto the background is left
// out.
StatusOr<SceneResult> RecognizeCluster(
    const Cloud& cluster, const std::optional<Eigen::Vector4f>& plane,
    const ModelSet& models, const PipelineOptions& options);

// Descriptors of a training view. A scene contributes its largest object,
// a cluster its points without the background (as RecognizeCluster).
// kNotFound when a scene holds no object.
StatusOr<ViewDescriptor> DescribeView(
    const Cloud& cloud, InputKind kind,
    const std::optional<Eigen::Vector4f>& plane,
    const PipelineOptions& options);

}  // namespace mugshot
