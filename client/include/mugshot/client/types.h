// Plain value types of the mugshot client API: what goes in (clouds and
// options) and what comes back (recognitions, object summaries, server info).
// No protobuf or gRPC types, so robot code can hold and copy them freely.
// Units: metres and radians unless a name says otherwise (_mm, _ms).
#pragma once

#include <array>
#include <chrono>
#include <cstdint>
#include <functional>
#include <map>
#include <optional>
#include <string>
#include <variant>
#include <vector>

#include "mugshot/wire/codec.h"

namespace mugshot::client {

// ------------------------------------------------------------------ input

enum class DepthEncoding { kRvl, kZstd };            // both lossless
enum class ColorEncoding { kNone, kJpeg, kPng, kZstd };  // only JPEG is lossy

// An organized, registered RGB-D frame. depth.data holds depth counts
// (0 = no return); a point is z = count * depth_unit_m. color may be empty
// (width 0): the points are then grey. When present it must have the same
// size as depth. The encodings choose how the frame travels; they do not
// change what the server sees except for JPEG's loss.
struct RgbdInput {
  wire::DepthImage depth;
  wire::ColorImage color;
  wire::Intrinsics intrinsics;
  float depth_unit_m = 0.001f;
  DepthEncoding depth_encoding = DepthEncoding::kRvl;
  ColorEncoding color_encoding = ColorEncoding::kJpeg;
  int jpeg_quality = 90;  // [1, 100]
};

// A pre-segmented, unorganized set of finite points (metres, camera frame).
// Points are quantised to quantum_m on the wire (1 mm default). Non-finite
// points make the call fail with kInvalidArgument; drop them first (the PCL
// adapter does).
struct ClusterInput {
  wire::Points points;
  // The supporting plane n.x + d = 0 (unit n, towards the camera), if known.
  std::optional<std::array<float, 4>> plane;
  float quantum_m = 0.001f;
};

// How the server should read a cloud. kAuto: frames are scenes; clusters
// are checked on the server (a big plane with objects on it is a scene).
enum class CloudKind { kAuto, kScene, kCluster };

struct CloudInput {
  std::variant<RgbdInput, ClusterInput> data;
  CloudKind kind = CloudKind::kAuto;
};

// -------------------------------------------------------------- options

enum class Metric { kDefault, kL1, kL2, kBhattacharyya, kKL, kChi2, kHIK };
enum class Stages { kDefault, kVfh, kVfhGeometry, kVfhGeometryColor };

// "l1", "l2", "bhattacharyya", "kl", "chi2", "hik"; nullopt otherwise.
std::optional<Metric> ParseMetric(const std::string& name);
// "vfh", "vfh+geometry", "vfh+geometry+color"; nullopt otherwise.
std::optional<Stages> ParseStages(const std::string& name);
std::optional<DepthEncoding> ParseDepthEncoding(const std::string& name);
std::optional<ColorEncoding> ParseColorEncoding(const std::string& name);

struct ClassifyOptions {
  Metric metric = Metric::kDefault;  // server default: chi2
  Stages stages = Stages::kDefault;  // server default: all three
  uint32_t k = 0;                    // VFH candidates; 0 = server default
  uint32_t max_objects = 0;          // 0 = server default
  bool disable_unknown = false;      // always report the best label
  // A label whose confidence is below this comes back "unknown"; [0, 1],
  // 0 = none. Ignored with disable_unknown.
  float min_confidence = 0.0f;
  // Ask for ObjectResult::indices (input pixel/point indices per object).
  bool include_indices = false;
};

// Per-call overrides of ClientOptions.
struct CallOptions {
  std::optional<std::chrono::milliseconds> timeout;
};

// ----------------------------------------------------------------- output

struct Vec3 {
  float x = 0.0f, y = 0.0f, z = 0.0f;
};

struct Geometry {
  // Extents in the plane frame; without a plane "up" is the camera's -y.
  float height_m = 0.0f;
  float major_m = 0.0f;
  float minor_m = 0.0f;
  bool plane_known = false;
};

// Axis-aligned box in the camera frame.
struct CameraBox {
  Vec3 min, max;
};
// Oriented box standing on the plane: base centre (camera coordinates), yaw
// of the major side about the plane normal, extents (major, minor, height).
struct PlaneBox {
  Vec3 base_center;
  float yaw_rad = 0.0f;
  Vec3 extents;
};
struct Boxes {
  CameraBox camera;
  PlaneBox plane;
};

// One kNN candidate with its per-stage distances.
struct Candidate {
  int64_t view_id = 0;
  std::string object;
  float vfh_distance = 0.0f;
  float height_diff_mm = 0.0f;
  float major_diff_mm = 0.0f;
  float minor_diff_mm = 0.0f;
  float geometry_distance = 0.0f;
  float color_distance = 0.0f;
  float score = 0.0f;
};

struct ObjectResult {
  std::string label;       // an object name or "unknown"
  float confidence = 0.0f;  // [0, 1]
  std::string best_label;  // the best match even when label is "unknown"
  std::string unknown_reason;
  uint32_t points = 0;  // points in the segmented object
  Geometry geometry;
  Boxes boxes;
  std::vector<Candidate> candidates;  // best first
  // Input point indices (frames: v * width + u); only with include_indices.
  std::vector<uint32_t> indices;
};

struct Timings {
  double segmentation_ms = 0.0;
  double descriptors_ms = 0.0;
  double matching_ms = 0.0;
  double decode_ms = 0.0;
  double total_ms = 0.0;  // server side
};

struct ClassifyResult {
  std::vector<ObjectResult> objects;  // largest (most points) first
  std::optional<std::array<float, 4>> plane;  // the supporting plane, if any
  Timings timings;
};

struct AddViewResult {
  int64_t view_id = 0;
  bool created = false;  // false: an identical view was already stored
  Geometry geometry;
};

// One view of a bulk upload. metadata is stored with the view verbatim.
struct ViewUpload {
  std::string object;
  CloudInput cloud;
  std::map<std::string, std::string> metadata;
};

// Summary of a bulk upload, from the server.
struct BulkResult {
  uint32_t received = 0;
  uint32_t created = 0;
  uint32_t duplicates = 0;  // already stored, skipped by the server
  uint32_t failed = 0;
  std::vector<int64_t> view_ids;  // in upload order; 0 for failures
  std::vector<std::string> errors;  // "view N: reason"
};

// Reported after each view has been handed to the stream.
struct BulkProgress {
  std::size_t sent = 0;
  std::size_t total = 0;  // 0 when unknown (generator uploads)
  uint64_t bytes_sent = 0;  // encoded request bytes so far
};
using ProgressCallback = std::function<void(const BulkProgress&)>;

struct ObjectInfo {
  std::string name;
  uint32_t view_count = 0;
  Geometry mean_geometry;
  Geometry min_geometry;
  Geometry max_geometry;
  std::chrono::system_clock::time_point created;
};

struct Info {
  std::string version;
  std::string descriptor_settings;  // canonical JSON
  std::vector<std::string> metrics;
  std::vector<std::string> stages;
  uint32_t object_count = 0;
  uint64_t view_count = 0;
  uint64_t database_bytes = 0;
  std::string database_path;
  uint64_t max_message_bytes = 0;
  // Highest seq of the server's change log (what read replicas follow).
  uint64_t change_seq = 0;
  // Set only when the server is a read replica (mugshotd --replica-of).
  struct Replica {
    std::string writer;  // HOST:PORT it follows
    bool connected = false;
    uint64_t applied_seq = 0;
    uint64_t writer_seq = 0;   // as last heard from the writer
    uint64_t lag_changes = 0;  // writer_seq - applied_seq
    uint64_t last_contact_ms_ago = 0;  // 0: never heard from the writer
    std::string last_error;
  };
  std::optional<Replica> replica;
};

// grpc.health.v1 serving status.
enum class HealthStatus { kUnknown, kServing, kNotServing, kServiceUnknown };
const char* HealthStatusName(HealthStatus s);  // "SERVING", ...

}  // namespace mugshot::client
