// Requests into core types and results back into responses: the decoding
// and validation of frames and packed clusters (a frame's colour decoding
// and back-projection shared with a helper thread), the request options and
// metadata rules, and the protobuf forms of results.
#include "convert.h"

#include "text.h"

#include <spdlog/fmt/fmt.h>

#include <algorithm>
#include <cmath>
#include <condition_variable>
#include <exception>
#include <limits>
#include <mutex>
#include <numeric>
#include <system_error>
#include <thread>
#include <utility>
#include <vector>

namespace mugshot::server {
namespace {

bool Finite(float v) { return std::isfinite(v); }

// Prefixes a decoder's message with the field it came from, keeping the code.
Status Annotate(const Status& s, std::string_view field) {
  return Status(s.code(), fmt::format("{}: {}", field, s.message()));
}

StatusOr<wire::DepthCodec> DepthCodecOf(int e) {
  switch (e) {
    case v1::DEPTH_ENCODING_RVL: return wire::DepthCodec::kRvl;
    case v1::DEPTH_ENCODING_ZSTD: return wire::DepthCodec::kZstd;
    case v1::DEPTH_ENCODING_UNSPECIFIED:
      return InvalidArgumentError(
          "frame.depth_encoding is DEPTH_ENCODING_UNSPECIFIED: set RVL or ZSTD");
    default:
      return InvalidArgumentError(
          fmt::format("frame.depth_encoding has unknown value {}", e));
  }
}

StatusOr<wire::ColorCodec> ColorCodecOf(int e) {
  switch (e) {
    case v1::COLOR_ENCODING_NONE: return wire::ColorCodec::kNone;
    case v1::COLOR_ENCODING_JPEG: return wire::ColorCodec::kJpeg;
    case v1::COLOR_ENCODING_PNG: return wire::ColorCodec::kPng;
    case v1::COLOR_ENCODING_ZSTD: return wire::ColorCodec::kZstd;
    case v1::COLOR_ENCODING_UNSPECIFIED:
      return InvalidArgumentError(
          "frame.color_encoding is COLOR_ENCODING_UNSPECIFIED: set "
          "COLOR_ENCODING_NONE for a depth-only frame");
    default:
      return InvalidArgumentError(
          fmt::format("frame.color_encoding has unknown value {}", e));
  }
}

// The codecs a frame names.
struct FrameCodecs {
  wire::DepthCodec depth = wire::DepthCodec::kRvl;   // of frame.depth
  wire::ColorCodec color = wire::ColorCodec::kNone;  // of frame.color
};

// A frame's size, intrinsics, depth unit and encodings checked against
// limits, and its payloads present as its encodings say, before anything is
// decoded. kInvalidArgument naming the field.
StatusOr<FrameCodecs> CheckFrame(const v1::RgbdFrame& f,
                                 const wire::Limits& limits) {
  if (f.width() == 0 || f.height() == 0) {
    return InvalidArgumentError(fmt::format(
        "frame width and height must be > 0 (got {}x{})", f.width(),
        f.height()));
  }
  if (f.width() > limits.max_width || f.height() > limits.max_height ||
      static_cast<uint64_t>(f.width()) * f.height() > limits.max_pixels) {
    return InvalidArgumentError(fmt::format(
        "frame size {}x{} exceeds the limit of {}x{} ({} pixels)", f.width(),
        f.height(), limits.max_width, limits.max_height, limits.max_pixels));
  }
  if (!Finite(f.fx()) || !Finite(f.fy()) || f.fx() <= 0 || f.fy() <= 0) {
    return InvalidArgumentError(fmt::format(
        "frame intrinsics fx, fy must be finite and > 0 (got {}, {})", f.fx(),
        f.fy()));
  }
  if (!Finite(f.cx()) || !Finite(f.cy())) {
    return InvalidArgumentError(fmt::format(
        "frame intrinsics cx, cy must be finite (got {}, {})", f.cx(), f.cy()));
  }
  if (!Finite(f.depth_unit_m()) || f.depth_unit_m() <= 0) {
    return InvalidArgumentError(fmt::format(
        "frame.depth_unit_m must be finite and > 0 (got {})",
        f.depth_unit_m()));
  }
  MUGSHOT_ASSIGN_OR_RETURN(wire::DepthCodec depth_codec,
                           DepthCodecOf(f.depth_encoding()));
  MUGSHOT_ASSIGN_OR_RETURN(wire::ColorCodec color_codec,
                           ColorCodecOf(f.color_encoding()));
  if (f.depth().empty()) return InvalidArgumentError("frame.depth is empty");
  if (color_codec != wire::ColorCodec::kNone && f.color().empty()) {
    return InvalidArgumentError(
        "frame.color is empty but color_encoding is not COLOR_ENCODING_NONE");
  }
  if (color_codec == wire::ColorCodec::kNone && !f.color().empty()) {
    return InvalidArgumentError(
        "frame.color is set but color_encoding is COLOR_ENCODING_NONE");
  }
  return FrameCodecs{depth_codec, color_codec};
}

// A width x height cloud for a frame's back-projection, its points
// value-initialised, and sink pointed at their xyz and colour.
Cloud::Ptr NewFrameCloud(uint32_t width, uint32_t height,
                         wire::PointSink* sink) {
  Cloud::Ptr cloud(new Cloud);
  cloud->points.resize(static_cast<std::size_t>(width) * height);
  Cloud& c = *cloud;
  c.width = width;
  c.height = height;
  c.is_dense = false;
  // Back-projected straight into the PCL points (colour is stored BGRA).
  sink->xyz = reinterpret_cast<unsigned char*>(&c.points[0].x);
  sink->xyz_stride = sizeof(Point);
  sink->rgb[0] = &c.points[0].r;
  sink->rgb[1] = &c.points[0].g;
  sink->rgb[2] = &c.points[0].b;
  sink->rgb_stride = sizeof(Point);
  return cloud;
}

StatusOr<DecodedCloud> DecodeFrame(const v1::RgbdFrame& f,
                                   const wire::Limits& limits,
                                   std::size_t threads) {
  MUGSHOT_ASSIGN_OR_RETURN(const FrameCodecs codecs, CheckFrame(f, limits));
  const wire::DepthCodec depth_codec = codecs.depth;
  const wire::ColorCodec color_codec = codecs.color;

  wire::Intrinsics intr;
  intr.fx = f.fx();
  intr.fy = f.fy();
  intr.cx = f.cx();
  intr.cy = f.cy();
  StatusOr<wire::ColorImage> color = wire::ColorImage();
  StatusOr<wire::DepthImage> depth = InternalError("depth not decoded");
  DecodedCloud out;
  out.from_frame = true;
  out.has_color = color_codec != wire::ColorCodec::kNone;
  wire::PointSink sink;
  auto decode_color = [&] {
    color = wire::DecodeColor(f.color(), color_codec, f.width(), f.height(),
                              limits);
  };
  auto rows = [&](uint32_t begin, uint32_t end) {
    return wire::PointsFromFrameRowsInto(*depth, *color, intr, f.depth_unit_m(),
                                         sink, begin, end);
  };

  // When the caller has a thread to spare (an idle server), the colour image
  // decodes on a second thread while the depth decodes here and the cloud is
  // allocated; then that thread, still awake, back-projects the lower half of
  // the rows while this one does the upper half. (A thread started on this
  // VM's idle vCPU can start 2-3 ms late: docs/PERFORMANCE.md.)
  struct Handoff {
    std::mutex mu;
    std::condition_variable cv;
    bool color_done = false;  // `color` is final
    bool depth_done = false;  // `depth`, the cloud and `sink` are final
    bool go = false;          // ... and the lower half is the helper's
  } handoff;
  const uint32_t split = f.height() / 2;
  StatusOr<std::size_t> lower = std::size_t{0};
  std::thread helper;
  if (color_codec != wire::ColorCodec::kNone && threads > 1) {
    try {
      helper = std::thread([&] {
        try {
          decode_color();
        } catch (const std::exception& e) {
          color = InternalError(std::string("colour decode: ") + e.what());
        }
        std::unique_lock<std::mutex> lock(handoff.mu);
        handoff.color_done = true;
        handoff.cv.notify_all();
        handoff.cv.wait(lock, [&] { return handoff.depth_done; });
        if (!handoff.go || !color.ok()) return;
        lock.unlock();
        try {
          lower = rows(split, f.height());
        } catch (const std::exception& e) {
          lower = InternalError(std::string("back-projection: ") + e.what());
        }
      });
    } catch (const std::system_error&) {
      // No thread to be had: everything below runs here.
    }
  }
  const bool shared = helper.joinable();
  {
    // Releases and joins the helper on every way out, an exception included.
    struct ReleaseAndJoin {
      Handoff& h;
      std::thread& t;
      ~ReleaseAndJoin() {
        {
          std::lock_guard<std::mutex> lock(h.mu);
          h.depth_done = true;
        }
        h.cv.notify_all();
        if (t.joinable()) t.join();
      }
    } release_and_join{handoff, helper};
    depth = wire::DecodeDepth(f.depth(), depth_codec, f.width(), f.height(),
                              limits);
    // The cloud's allocation and PCL's value-initialisation of every point
    // (~10 MB at VGA) take place while the JPEG still decodes (it takes
    // longer than the depth), instead of after it.
    if (depth.ok()) out.cloud = NewFrameCloud(f.width(), f.height(), &sink);
    if (shared) {
      std::unique_lock<std::mutex> lock(handoff.mu);
      handoff.go = depth.ok();
      handoff.depth_done = true;
      handoff.cv.notify_all();
      handoff.cv.wait(lock, [&] { return handoff.color_done; });
    } else if (color_codec != wire::ColorCodec::kNone) {
      decode_color();
    }
    if (depth.ok() && color.ok()) {
      auto upper = rows(0, shared ? split : f.height());
      if (!upper.ok()) return Annotate(upper.status(), "frame");
      out.finite_points = *upper;
    }
  }  // the helper's half is done here
  if (!depth.ok()) return Annotate(depth.status(), "frame.depth");
  if (!color.ok()) return Annotate(color.status(), "frame.color");
  if (!lower.ok()) return Annotate(lower.status(), "frame");
  out.finite_points += *lower;
  if (out.finite_points == 0) {
    return InvalidArgumentError(
        "frame has no valid depth: every pixel is 0 (no return)");
  }
  return out;
}

StatusOr<DecodedCloud> DecodePacked(const v1::PackedCluster& pc,
                                    const wire::Limits& limits) {
  if (pc.point_count() == 0) {
    return InvalidArgumentError("cluster.point_count is 0");
  }
  if (pc.point_count() > limits.max_cluster_points) {
    return InvalidArgumentError(fmt::format(
        "cluster.point_count {} exceeds the limit of {}", pc.point_count(),
        limits.max_cluster_points));
  }
  if (!Finite(pc.quantum_m()) || pc.quantum_m() <= 0 ||
      pc.quantum_m() > 0.1f) {
    return InvalidArgumentError(fmt::format(
        "cluster.quantum_m must be finite and in (0, 0.1] metres (got {})",
        pc.quantum_m()));
  }
  if (pc.data().empty()) return InvalidArgumentError("cluster.data is empty");

  DecodedCloud out;
  if (pc.plane_size() != 0) {
    if (pc.plane_size() != 4) {
      return InvalidArgumentError(fmt::format(
          "cluster.plane must have 0 or 4 values (got {})", pc.plane_size()));
    }
    Eigen::Vector4f p(pc.plane(0), pc.plane(1), pc.plane(2), pc.plane(3));
    if (!p.allFinite()) {
      return InvalidArgumentError("cluster.plane has a non-finite value");
    }
    // In double: the squared length of a float normal can overflow float
    // (fuzzer input (-1e34, ...)), which would "normalise" it to zero.
    Eigen::Vector4d pd = p.cast<double>();
    const double norm = pd.head<3>().norm();
    if (!(norm > 1e-6) || !std::isfinite(norm)) {
      return InvalidArgumentError("cluster.plane has a zero or huge normal");
    }
    pd /= norm;
    if (pd[3] < 0) pd = -pd;  // the sensor on the positive side (segmentation.h)
    p = pd.cast<float>();
    if (!p.allFinite() || std::abs(p.head<3>().norm() - 1.0f) > 1e-3f) {
      return InvalidArgumentError("cluster.plane is not a usable plane");
    }
    out.plane = p;
  }

  auto pts = wire::DecodeCluster(pc.data(), pc.point_count(), pc.quantum_m(),
                                 limits);
  if (!pts.ok()) return Annotate(pts.status(), "cluster.data");
  if (pts->size() != pc.point_count()) {
    return InvalidArgumentError(fmt::format(
        "cluster.data holds {} points but point_count is {}", pts->size(),
        pc.point_count()));
  }
  out.cloud = CloudFromPoints(*pts);
  out.finite_points = out.cloud->size();
  for (const Point& p : out.cloud->points) {
    if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z)) {
      return InvalidArgumentError("cluster.data has a non-finite point");
    }
  }
  out.kind = InputKind::kCluster;
  return out;
}

}  // namespace

bool IsLargeInput(const v1::Cloud& msg) {
  switch (msg.data_case()) {
    case v1::Cloud::kFrame:
      return static_cast<uint64_t>(msg.frame().width()) *
                 msg.frame().height() >
             kLargeInputPoints;
    case v1::Cloud::kCluster:
      return msg.cluster().point_count() > kLargeInputPoints;
    case v1::Cloud::DATA_NOT_SET:
      return false;
  }
  return false;
}

StatusOr<DecodedCloud> DecodeCloud(const v1::Cloud& msg,
                                   const wire::Limits& limits,
                                   std::size_t threads) {
  if (!v1::Cloud_Kind_IsValid(msg.kind())) {
    return InvalidArgumentError(
        fmt::format("cloud.kind has unknown value {}", msg.kind()));
  }
  StatusOr<DecodedCloud> out = InvalidArgumentError("cloud is missing");
  switch (msg.data_case()) {
    case v1::Cloud::kFrame:
      out = DecodeFrame(msg.frame(), limits, threads);
      break;
    case v1::Cloud::kCluster: out = DecodePacked(msg.cluster(), limits); break;
    case v1::Cloud::DATA_NOT_SET:
      return InvalidArgumentError(
          "cloud is missing: set cloud.frame or cloud.cluster");
  }
  if (!out.ok()) return out;
  // AUTO: frames are scenes, clusters are clusters (see the proto).
  if (msg.kind() == v1::Cloud::KIND_SCENE) out->kind = InputKind::kScene;
  if (msg.kind() == v1::Cloud::KIND_CLUSTER) out->kind = InputKind::kCluster;
  return out;
}

Status ValidateMetadata(
    const google::protobuf::Map<std::string, std::string>& metadata) {
  if (metadata.size() > static_cast<std::size_t>(kMaxMetadataEntries)) {
    return InvalidArgumentError(
        fmt::format("metadata has {} entries; the limit is {}",
                    metadata.size(), kMaxMetadataEntries));
  }
  for (const auto& [key, value] : metadata) {
    if (key.empty() || key.size() > 128) {
      return InvalidArgumentError(fmt::format(
          "metadata key must be 1..128 bytes (got {})", key.size()));
    }
    MUGSHOT_RETURN_IF_ERROR(ValidateText(key, "metadata key", false));
    if (value.size() > 4096) {
      return InvalidArgumentError(fmt::format(
          "metadata value of '{}' is {} bytes; the limit is 4096", key,
          value.size()));
    }
    MUGSHOT_RETURN_IF_ERROR(ValidateText(value, "metadata value", true));
  }
  return OkStatus();
}

StatusOr<PipelineOptions> ApplyClassifyOptions(
    const v1::ClassifyOptions& opt, const PipelineOptions& defaults) {
  PipelineOptions o = defaults;
  switch (opt.metric()) {
    case v1::METRIC_UNSPECIFIED: break;
    case v1::METRIC_L1: o.classify.metric = Metric::kL1; break;
    case v1::METRIC_L2: o.classify.metric = Metric::kL2; break;
    case v1::METRIC_BHATTACHARYYA:
      o.classify.metric = Metric::kBhattacharyya;
      break;
    case v1::METRIC_KL: o.classify.metric = Metric::kKL; break;
    case v1::METRIC_CHI2: o.classify.metric = Metric::kChi2; break;
    case v1::METRIC_HIK: o.classify.metric = Metric::kHIK; break;
    default:
      return InvalidArgumentError(
          fmt::format("options.metric has unknown value {}", opt.metric()));
  }
  switch (opt.stages()) {
    case v1::STAGES_UNSPECIFIED: break;
    case v1::STAGES_VFH: o.classify.stages = Stages::kVfh; break;
    case v1::STAGES_VFH_GEOMETRY:
      o.classify.stages = Stages::kVfhGeometry;
      break;
    case v1::STAGES_VFH_GEOMETRY_COLOR:
      o.classify.stages = Stages::kVfhGeometryColor;
      break;
    default:
      return InvalidArgumentError(
          fmt::format("options.stages has unknown value {}", opt.stages()));
  }
  if (opt.k() > kMaxK) {
    return InvalidArgumentError(fmt::format(
        "options.k must be 1..{} (0 = 10); got {}", kMaxK, opt.k()));
  }
  o.classify.k = opt.k() == 0 ? 10 : static_cast<int>(opt.k());
  if (opt.max_objects() > kMaxObjects) {
    return InvalidArgumentError(fmt::format(
        "options.max_objects must be <= {} (0 = server default); got {}",
        kMaxObjects, opt.max_objects()));
  }
  if (opt.max_objects() != 0) {
    o.max_objects = static_cast<int>(opt.max_objects());
  }
  o.classify.allow_unknown = !opt.disable_unknown();
  if (!(opt.min_confidence() >= 0.0f && opt.min_confidence() <= 1.0f)) {
    return InvalidArgumentError(fmt::format(
        "options.min_confidence must be in [0, 1] (0 = none); got {}",
        opt.min_confidence()));
  }
  o.classify.min_confidence = opt.min_confidence();
  return o;
}

wire::Points PointsFromCloud(const Cloud& cloud) {
  wire::Points out;
  out.xyz.reserve(3 * cloud.size());
  out.rgb.reserve(3 * cloud.size());
  for (const Point& p : cloud.points) {
    if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z)) {
      continue;
    }
    out.xyz.insert(out.xyz.end(), {p.x, p.y, p.z});
    out.rgb.insert(out.rgb.end(), {p.r, p.g, p.b});
  }
  return out;
}

Cloud::Ptr CloudFromPoints(const wire::Points& points) {
  Cloud::Ptr c(new Cloud);
  const std::size_t n = points.size();
  c->points.resize(n);
  const bool has_rgb = points.rgb.size() == 3 * n;
  for (std::size_t i = 0; i < n; ++i) {
    Point& p = c->points[i];
    p.x = points.xyz[3 * i];
    p.y = points.xyz[3 * i + 1];
    p.z = points.xyz[3 * i + 2];
    p.r = has_rgb ? points.rgb[3 * i] : 128;
    p.g = has_rgb ? points.rgb[3 * i + 1] : 128;
    p.b = has_rgb ? points.rgb[3 * i + 2] : 128;
  }
  c->width = static_cast<uint32_t>(n);
  c->height = 1;
  c->is_dense = true;
  return c;
}

void ToProto(const Geometry& g, v1::Geometry* out) {
  out->set_height_m(g.height_m);
  out->set_major_m(g.major_m);
  out->set_minor_m(g.minor_m);
  out->set_plane_known(g.plane_known);
}

namespace {
void SetVec(const Eigen::Vector3f& v, v1::Vec3* out) {
  out->set_x(v.x());
  out->set_y(v.y());
  out->set_z(v.z());
}

uint32_t PointCount(const ObjectResult& o) {
  if (!o.indices.empty()) return static_cast<uint32_t>(o.indices.size());
  return static_cast<uint32_t>(std::max(o.descriptor.num_points, 0));
}
}  // namespace

void ToProto(const SceneResult& result, bool include_indices,
             v1::ClassifyResponse* out) {
  std::vector<std::size_t> order(result.objects.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
    return PointCount(result.objects[a]) > PointCount(result.objects[b]);
  });
  for (std::size_t i : order) {
    const ObjectResult& o = result.objects[i];
    v1::ObjectResult* r = out->add_objects();
    r->set_label(o.recognition.label);
    r->set_confidence(o.recognition.confidence);
    r->set_best_label(o.recognition.best_label);
    r->set_unknown_reason(o.recognition.unknown_reason);
    r->set_point_count(PointCount(o));
    ToProto(o.descriptor.geometry, r->mutable_geometry());
    SetVec(o.camera_box.min, r->mutable_camera_min());
    SetVec(o.camera_box.max, r->mutable_camera_max());
    SetVec(o.plane_box.base_center, r->mutable_plane_base_center());
    r->set_plane_yaw_rad(o.plane_box.yaw_rad);
    SetVec(o.plane_box.extents, r->mutable_plane_extents());
    for (const Candidate& c : o.recognition.candidates) {
      v1::Candidate* pc = r->add_candidates();
      pc->set_view_id(c.view_id);
      pc->set_object(c.label);
      pc->set_vfh_distance(c.vfh_distance);
      pc->set_height_diff_mm(c.height_diff_mm);
      pc->set_major_diff_mm(c.major_diff_mm);
      pc->set_minor_diff_mm(c.minor_diff_mm);
      pc->set_geometry_distance(c.geometry_distance);
      pc->set_color_distance(c.color_distance);
      pc->set_score(c.score);
    }
    if (include_indices) {
      r->mutable_indices()->Reserve(static_cast<int>(o.indices.size()));
      for (int idx : o.indices) {
        if (idx >= 0) r->add_indices(static_cast<uint32_t>(idx));
      }
    }
  }
  if (result.plane.has_value()) {
    for (int i = 0; i < 4; ++i) out->add_plane(result.plane->coefficients[i]);
  }
  const Timings& t = result.timings;
  out->mutable_timings()->set_segmentation_ms(t.segmentation_ms);
  out->mutable_timings()->set_descriptors_ms(t.descriptors_ms);
  out->mutable_timings()->set_matching_ms(t.matching_ms);
}

}  // namespace mugshot::server
