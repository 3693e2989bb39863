// End-to-end recognition: segmentation -> descriptors -> meta-classifier.
//
// Plane-box frame: e1 is the camera x axis projected onto the plane (the
// image's horizontal), e2 = n x e1 with n the plane normal; yaw_rad is the
// angle of the minimum-area rectangle's major side from e1 towards e2,
// folded into (-pi/2, pi/2] (a side has no direction). Without a plane "up"
// is the camera -y axis and the base is the cluster's lowest point, as in
// ComputeGeometry.
#include "mugshot/core/pipeline.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <exception>
#include <limits>
#include <string>
#include <utility>
#include <vector>

#include "parallel.h"
#include "planar.h"

namespace mugshot {
namespace {

using Clock = std::chrono::steady_clock;

double Ms(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double, std::milli>(b - a).count();
}

bool IsFinite(const Point& p) {
  return std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z);
}

CameraBox ComputeCameraBox(const Cloud& cloud) {
  CameraBox box;
  Eigen::Vector3f lo = Eigen::Vector3f::Constant(
      std::numeric_limits<float>::infinity());
  Eigen::Vector3f hi = -lo;
  bool any = false;
  for (const auto& p : cloud) {
    if (!IsFinite(p)) continue;
    lo = lo.cwiseMin(p.getVector3fMap());
    hi = hi.cwiseMax(p.getVector3fMap());
    any = true;
  }
  if (any) {
    box.min = lo;
    box.max = hi;
  }
  return box;
}

using Vec2 = Eigen::Vector2d;

PlaneBox ComputePlaneBox(const Cloud& cloud,
                         const std::optional<Eigen::Vector4f>& plane) {
  PlaneBox box;
  Eigen::Vector3d n(0.0, -1.0, 0.0);
  double d = 0.0;
  bool known = false;
  if (plane) {
    const Eigen::Vector4d p = plane->cast<double>();
    const double norm = p.head<3>().norm();
    if (p.allFinite() && norm > 1e-9) {
      n = p.head<3>() / norm;
      d = p[3] / norm;
      if (d < 0) {  // sensor on the positive side, as segmentation.h promises
        n = -n;
        d = -d;
      }
      known = true;
    }
  }
  Eigen::Vector3d e1 = Eigen::Vector3d::UnitX() - n * n.x();
  if (e1.norm() < 1e-6) e1 = n.unitOrthogonal();
  e1.normalize();
  const Eigen::Vector3d e2 = n.cross(e1);

  std::vector<Vec2> flat;
  double hmin = std::numeric_limits<double>::infinity(), hmax = -hmin;
  for (const auto& p : cloud) {
    if (!IsFinite(p)) continue;
    const Eigen::Vector3d x = p.getVector3fMap().cast<double>();
    const double h = n.dot(x) + d;
    hmin = std::min(hmin, h);
    hmax = std::max(hmax, h);
    flat.emplace_back(e1.dot(x), e2.dot(x));
  }
  if (flat.empty()) return box;
  const double base = known ? 0.0 : hmin;
  const internal::Rect2D r =
      internal::MinAreaRect(internal::ConvexHull(std::move(flat)));
  // The point of height `base` above the plane under the rectangle centre.
  const Eigen::Vector3d c =
      e1 * r.center.x() + e2 * r.center.y() + n * (base - d);
  box.base_center = c.cast<float>();
  box.yaw_rad = static_cast<float>(r.yaw_rad);
  box.extents = Eigen::Vector3f(static_cast<float>(r.major),
                                static_cast<float>(r.minor),
                                static_cast<float>(std::max(0.0, hmax - base)));
  return box;
}

bool LooksLikeScene(const Cloud& cloud) {
  if (cloud.height > 1) return true;
  std::size_t finite = 0;
  for (const auto& p : cloud) finite += IsFinite(p) ? 1 : 0;
  if (finite == 0) return false;
  auto seg = SegmentScene(cloud, SegmentationOptions());
  if (!seg.ok() || seg->objects.empty()) return false;
  // A scene's support (table, floor) holds a large share of the returns; a
  // single object's flattest face rarely has clusters standing on it.
  return seg->plane.inlier_count >= 0.3 * static_cast<double>(finite);
}

}  // namespace

InputKind DetectInputKind(const Cloud& cloud) {
  try {
    return LooksLikeScene(cloud) ? InputKind::kScene : InputKind::kCluster;
  } catch (const std::exception&) {
    return InputKind::kCluster;
  }
}

namespace {

// Descriptors + classification of one cluster into `out`. kInvalidArgument
// from the descriptors (too few usable points) is returned to the caller,
// which decides whether a scene may skip the cluster.
Status RecognizeOne(const Cloud& cluster,
                    const std::optional<Eigen::Vector4f>& plane,
                    const ModelSet& models, const PipelineOptions& options,
                    ObjectResult* out, Timings* t) {
  const auto t0 = Clock::now();
  auto desc = ComputeDescriptors(cluster, plane, options.descriptors);
  const auto t1 = Clock::now();
  t->descriptors_ms += Ms(t0, t1);
  if (!desc.ok()) return desc.status();
  auto rec = models.Classify(*desc, options.classify);
  const auto t2 = Clock::now();
  t->matching_ms += Ms(t1, t2);
  if (!rec.ok()) return rec.status();
  out->descriptor = std::move(desc).value();
  out->recognition = std::move(rec).value();
  try {
    out->camera_box = ComputeCameraBox(cluster);
    out->plane_box = ComputePlaneBox(cluster, plane);
  } catch (const std::exception& e) {
    return InternalError(std::string("box computation failed: ") + e.what());
  }
  t->descriptors_ms += Ms(t2, Clock::now());
  return OkStatus();
}

std::size_t Limit(std::size_t n, int max_objects) {
  return max_objects > 0 ? std::min<std::size_t>(n, max_objects) : n;
}

// kDeadlineExceeded once options.cancelled() says so.
Status CheckCancelled(const PipelineOptions& options, std::size_t done,
                      std::size_t total) {
  if (!options.cancelled || !options.cancelled()) return OkStatus();
  return Status(StatusCode::kDeadlineExceeded,
                "recognition cancelled (deadline passed) after segmentation "
                "and " + std::to_string(done) + " of " +
                    std::to_string(total) + " objects");
}

}  // namespace

StatusOr<SceneResult> RecognizeScene(const Cloud& scene, const ModelSet& models,
                                     const PipelineOptions& options) {
  const auto start = Clock::now();
  SceneResult result;
  SegmentationOptions segmentation = options.segmentation;
  segmentation.threads = std::max(segmentation.threads, options.threads);
  if (options.cancelled) segmentation.cancelled = options.cancelled;
  auto seg = SegmentScene(scene, segmentation);
  const auto t_seg = Clock::now();
  result.timings.segmentation_ms = Ms(start, t_seg);
  if (!seg.ok()) return seg.status();
  result.plane = seg->plane;
  const std::optional<Eigen::Vector4f> plane = seg->plane.coefficients;
  const std::size_t n = Limit(seg->objects.size(), options.max_objects);
  MUGSHOT_RETURN_IF_ERROR(CheckCancelled(options, 0, n));

  // One slot per cluster, so that the result is in cluster order whichever
  // thread described which cluster.
  struct Slot {
    bool ran = false;
    Status status;
    ObjectResult obj;
    Timings timings;
  };
  std::vector<Slot> slots(n);
  std::atomic<std::size_t> finished{0};
  bool first_poll = true;
  Status cancelled;
  internal::ParallelFor(
      n, static_cast<std::size_t>(std::max(1, options.threads)),
      [&](std::size_t i) {
        Slot& slot = slots[i];
        slot.ran = true;
        if (seg->objects[i].cloud) {
          slot.status = RecognizeOne(*seg->objects[i].cloud, plane, models,
                                     options, &slot.obj, &slot.timings);
        }
        finished.fetch_add(1);
        // A cluster whose points cannot carry descriptors (e.g. too few with
        // normals) is not the scene's fault: it is skipped, the others go on.
        return slot.status.ok() ||
               slot.status.code() == StatusCode::kInvalidArgument;
      },
      [&] {
        // The first poll repeats the check just made above.
        if (!first_poll) {
          cancelled = CheckCancelled(options, finished.load(), n);
        }
        first_poll = false;
        return !cancelled.ok();
      });
  if (!cancelled.ok()) return cancelled;
  double descriptors = 0.0, matching = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    Slot& slot = slots[i];
    descriptors += slot.timings.descriptors_ms;
    matching += slot.timings.matching_ms;
    // Clusters are claimed in order, so an error is met before any cluster
    // it left unclaimed.
    if (!slot.ran) {
      return InternalError("recognition skipped cluster " + std::to_string(i));
    }
    if (slot.status.code() == StatusCode::kInvalidArgument) continue;
    if (!slot.status.ok()) return slot.status;
    if (!seg->objects[i].cloud) continue;
    slot.obj.indices = std::move(seg->objects[i].indices);
    result.objects.push_back(std::move(slot.obj));
  }
  // Wall-clock stages: with several threads the clusters' section is split
  // between descriptors and matching in proportion to their thread times.
  const auto end = Clock::now();
  const double section = Ms(t_seg, end);
  const double busy = descriptors + matching;
  result.timings.descriptors_ms =
      busy > 0.0 ? section * descriptors / busy : section;
  result.timings.matching_ms = busy > 0.0 ? section * matching / busy : 0.0;
  result.timings.total_ms = Ms(start, end);
  return result;
}

StatusOr<SceneResult> RecognizeCluster(
    const Cloud& cluster, const std::optional<Eigen::Vector4f>& plane,
    const ModelSet& models, const PipelineOptions& options) {
  const auto start = Clock::now();
  SceneResult result;
  ObjectResult obj;
  std::vector<int> kept;
  const Cloud::Ptr main = DropBackground(cluster, options.segmentation, &kept);
  result.timings.segmentation_ms = Ms(start, Clock::now());
  MUGSHOT_RETURN_IF_ERROR(
      RecognizeOne(*main, plane, models, options, &obj, &result.timings));
  obj.indices = std::move(kept);
  result.objects.push_back(std::move(obj));
  if (plane) {
    Plane p;
    p.coefficients = *plane;
    result.plane = p;
  }
  result.timings.total_ms = Ms(start, Clock::now());
  return result;
}

StatusOr<ViewDescriptor> DescribeView(
    const Cloud& cloud, InputKind kind,
    const std::optional<Eigen::Vector4f>& plane,
    const PipelineOptions& options) {
  if (kind == InputKind::kCluster) {
    return ComputeDescriptors(*DropBackground(cloud, options.segmentation),
                              plane, options.descriptors);
  }
  auto seg = SegmentScene(cloud, options.segmentation);
  if (!seg.ok()) return seg.status();
  if (seg->objects.empty() || !seg->objects.front().cloud) {
    return NotFoundError("the scene holds no object above its plane");
  }
  // The caller's plane, when given, is better than our estimate.
  const std::optional<Eigen::Vector4f> p =
      plane ? plane : std::optional<Eigen::Vector4f>(seg->plane.coefficients);
  return ComputeDescriptors(*seg->objects.front().cloud, p,
                            options.descriptors);
}

}  // namespace mugshot
