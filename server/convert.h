// Conversions between the wire protocol (mugshot.v1) and core types, with
// the request validation that has to happen before any PCL work. Every
// function here is pure and thread-safe; errors are kInvalidArgument with a
// message that names the offending field.
#pragma once

#include <Eigen/Core>
#include <optional>
#include <string>
#include <string_view>

#include "mugshot/core/cloud.h"
#include "mugshot/core/pipeline.h"
#include "mugshot/core/status.h"
#include "mugshot/v1/mugshot.pb.h"
#include "mugshot/wire/codec.h"

namespace mugshot::server {

// A request's Cloud message, decoded.
// cloud: for a frame, organized width x height with NaN coordinates where
//   depth was 0 (is_dense = false); for a cluster, unorganized (height 1),
//   every point finite. Never null on success and holds >= 1 finite point.
// plane: PackedCluster.plane normalised to |n| = 1 and oriented d >= 0;
//   nullopt when none was sent or the input is a frame.
// has_color: false for a frame with COLOR_ENCODING_NONE (points are grey).
struct DecodedCloud {
  Cloud::Ptr cloud;
  std::optional<Eigen::Vector4f> plane;
  InputKind kind = InputKind::kScene;
  bool from_frame = false;
  bool has_color = true;
  std::size_t finite_points = 0;
};

// Validates and decodes. Errors: kInvalidArgument for a missing cloud,
// unspecified or unknown encodings/kinds, zero or over-limit dimensions,
// non-finite or non-positive intrinsics, depth_unit_m <= 0, quantum_m <= 0,
// a bad plane, payloads that do not decode, and clouds with no finite point.
// threads > 1 lets a frame's colour image decode on a second, short-lived
// thread beside its depth, which then back-projects the lower half of the
// rows; the result is the same (an exception on that thread, e.g.
// std::bad_alloc, comes back as kInternal instead of being thrown).
// True when the cloud declares more than kLargeInputPoints points (a frame's
// width x height, a cluster's point_count): twice a VGA frame, what the
// server runs on its separate pool of large requests. Reads the declared
// sizes only; decodes nothing.
inline constexpr uint64_t kLargeInputPoints = 2ull * 640 * 480;
bool IsLargeInput(const v1::Cloud& msg);

StatusOr<DecodedCloud> DecodeCloud(const v1::Cloud& msg,
                                   const wire::Limits& limits,
                                   std::size_t threads = 1);

// At most kMaxMetadataEntries; keys 1..128 bytes and values <= 4096 bytes,
// both valid UTF-8; keys without control characters.
inline constexpr int kMaxMetadataEntries = 32;
Status ValidateMetadata(
    const google::protobuf::Map<std::string, std::string>& metadata);

// Applies ClassifyOptions on top of the server defaults. k: 0 -> 10, else
// 1..kMaxK. max_objects: 0 -> default, else <= kMaxObjects.
inline constexpr uint32_t kMaxK = 100;
inline constexpr uint32_t kMaxObjects = 1024;
StatusOr<PipelineOptions> ApplyClassifyOptions(const v1::ClassifyOptions& opt,
                                               const PipelineOptions& defaults);

// Finite points of a cloud as wire points (NaNs dropped).
wire::Points PointsFromCloud(const Cloud& cloud);
// Unorganized cloud (height 1) of wire points.
Cloud::Ptr CloudFromPoints(const wire::Points& points);

void ToProto(const Geometry& g, v1::Geometry* out);
// Objects are written largest (most points) first.
void ToProto(const SceneResult& result, bool include_indices,
             v1::ClassifyResponse* out);

}  // namespace mugshot::server
