// Fuzzes the server's request path up to the first PCL algorithm: protobuf
// parsing of mugshot.v1.ClassifyRequest / AddViewRequest, then the same
// validation and decoding MugshotService::DoClassify / DoAddView run
// (server/text.h: ValidateObjectName; server/convert.h: ApplyClassifyOptions,
// ValidateMetadata, DecodeCloud).
//
// Input: [kind u8: bit 0, 0 = ClassifyRequest, 1 = AddViewRequest]
//        [serialized request...]
// Limits are the Kinect frame (640x480) and 100k cluster points so a run
// stays fast; the server's defaults are larger but the code path is the same.
//
// Contract checked on success (convert.h): a non-null cloud with >= 1 finite
// point; frames organized width x height and not dense; clusters unorganized
// with every point finite; a plane has |n| = 1 and d >= 0; an accepted
// object name is 1..128 bytes of UTF-8.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>

#include "convert.h"
#include "fuzz_util.h"
#include "text.h"
#include "mugshot/v1/mugshot.pb.h"
#include <google/protobuf/stubs/logging.h>

namespace {

using mugshot::StatusCode;

void CheckCloud(const mugshot::v1::Cloud& msg,
                const mugshot::wire::Limits& limits) {
  auto decoded = mugshot::server::DecodeCloud(msg, limits);
  if (std::getenv("MUGSHOT_FUZZ_VERBOSE")) {
    std::fprintf(stderr, "DecodeCloud: %s\n",
                 decoded.ok() ? "ok" : decoded.status().ToString().c_str());
  }
  if (!decoded.ok()) {
    FUZZ_REJECTED("DecodeCloud");
    FUZZ_CHECK(decoded.status().code() == StatusCode::kInvalidArgument);
    return;
  }
  const auto& d = *decoded;
  FUZZ_CHECK(d.cloud != nullptr);
  FUZZ_CHECK(d.finite_points >= 1 && d.finite_points <= d.cloud->size());
  if (d.from_frame) {
    FUZZ_CHECK(msg.has_frame());
    FUZZ_CHECK(d.cloud->width == msg.frame().width());
    FUZZ_CHECK(d.cloud->height == msg.frame().height());
    FUZZ_CHECK(d.cloud->size() ==
               size_t{msg.frame().width()} * msg.frame().height());
    FUZZ_CHECK(!d.cloud->is_dense);
    FUZZ_CHECK(!d.plane.has_value());
  } else {
    FUZZ_CHECK(msg.has_cluster());
    FUZZ_CHECK(d.cloud->height == 1);
    FUZZ_CHECK(d.cloud->size() == msg.cluster().point_count());
    for (const auto& p : d.cloud->points) {
      FUZZ_CHECK(std::isfinite(p.x) && std::isfinite(p.y) &&
                 std::isfinite(p.z));
    }
    if (d.plane) {
      FUZZ_CHECK(std::fabs(d.plane->head<3>().norm() - 1.0f) < 1e-3f);
      FUZZ_CHECK((*d.plane)[3] >= 0.0f);
    }
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  // Parse failures (e.g. invalid UTF-8 in a string field) are expected;
  // protobuf would log each one.
  static const bool quiet = [] {
    google::protobuf::SetLogHandler(nullptr);
    return true;
  }();
  (void)quiet;
  namespace v1 = mugshot::v1;
  namespace server = mugshot::server;
  if (size < 1) return 0;
  const bool add_view = data[0] & 1;
  const uint8_t* body = data + 1;
  const int body_size = static_cast<int>(size - 1);

  mugshot::wire::Limits limits;
  limits.max_width = 640;
  limits.max_height = 480;
  limits.max_pixels = 640 * 480;
  limits.max_cluster_points = 100'000;

  if (!add_view) {
    v1::ClassifyRequest req;
    if (!req.ParseFromArray(body, body_size)) {
      if (std::getenv("MUGSHOT_FUZZ_VERBOSE")) std::fprintf(stderr, "Parse: failed\n");
      FUZZ_REJECTED("ParseFromArray");
      return 0;
    }
    if (!req.has_cloud()) {
      if (std::getenv("MUGSHOT_FUZZ_VERBOSE")) std::fprintf(stderr, "request.cloud is missing\n");
      FUZZ_REJECTED("the missing cloud check");
      return 0;
    }
    auto options =
        server::ApplyClassifyOptions(req.options(), mugshot::PipelineOptions{});
    if (std::getenv("MUGSHOT_FUZZ_VERBOSE") && !options.ok()) {
      std::fprintf(stderr, "ApplyClassifyOptions: %s\n",
                   options.status().ToString().c_str());
    }
    if (!options.ok()) {
      FUZZ_REJECTED("ApplyClassifyOptions");
      FUZZ_CHECK(options.status().code() == StatusCode::kInvalidArgument);
      return 0;
    }
    FUZZ_CHECK(options->classify.k >= 1 &&
               options->classify.k <= static_cast<int>(server::kMaxK));
    CheckCloud(req.cloud(), limits);
  } else {
    v1::AddViewRequest req;
    if (!req.ParseFromArray(body, body_size)) {
      if (std::getenv("MUGSHOT_FUZZ_VERBOSE")) std::fprintf(stderr, "Parse: failed\n");
      FUZZ_REJECTED("ParseFromArray");
      return 0;
    }
    const auto name = server::ValidateObjectName(req.object());
    if (std::getenv("MUGSHOT_FUZZ_VERBOSE") && !name.ok()) {
      std::fprintf(stderr, "ValidateObjectName: %s\n", name.ToString().c_str());
    }
    if (!name.ok()) {
      FUZZ_REJECTED("ValidateObjectName");
      FUZZ_CHECK(name.code() == StatusCode::kInvalidArgument);
      return 0;
    }
    FUZZ_CHECK(!req.object().empty() && req.object().size() <= 128);
    FUZZ_CHECK(server::IsValidUtf8(req.object()));
    const auto meta = server::ValidateMetadata(req.metadata());
    if (std::getenv("MUGSHOT_FUZZ_VERBOSE") && !meta.ok()) {
      std::fprintf(stderr, "ValidateMetadata: %s\n", meta.ToString().c_str());
    }
    if (!meta.ok()) {
      FUZZ_REJECTED("ValidateMetadata");
      FUZZ_CHECK(meta.code() == StatusCode::kInvalidArgument);
      return 0;
    }
    FUZZ_CHECK(req.metadata().size() <=
               static_cast<size_t>(server::kMaxMetadataEntries));
    if (!req.has_cloud()) {
      if (std::getenv("MUGSHOT_FUZZ_VERBOSE")) std::fprintf(stderr, "request.cloud is missing\n");
      FUZZ_REJECTED("the missing cloud check");
      return 0;
    }
    CheckCloud(req.cloud(), limits);
  }
  return 0;
}
