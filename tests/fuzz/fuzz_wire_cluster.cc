// Fuzzes wire::DecodeCluster, the server's first look at PackedCluster.data.
//
// Input: [point_count u32] [quantum_m f32 bits] [payload...]
// Both are taken raw (NaN, 0, negative and huge quanta are reachable); the
// limit is 100k points so a run stays fast while the over-limit path is
// still reachable.
//
// Contract checked on success: xyz has 3 floats per point, rgb 0 or 3
// bytes per point, and while the coordinates are well inside float
// precision (|q| < 2^20 quanta) re-encoding is lossless.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>

#include "fuzz_util.h"
#include "mugshot/wire/codec.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace mugshot::wire;
  mugshot::fuzz::Input in(data, size);
  const uint32_t count = in.U32();
  const float quantum = in.F32();
  Limits limits;
  limits.max_cluster_points = 100'000;

  auto pts = DecodeCluster(in.Rest(), count, quantum, limits);
  if (std::getenv("MUGSHOT_FUZZ_VERBOSE")) {
    std::fprintf(stderr, "DecodeCluster: %s\n",
                 pts.ok() ? "ok" : pts.status().ToString().c_str());
  }
  if (!pts.ok()) {
    FUZZ_REJECTED("DecodeCluster");
    FUZZ_CHECK(pts.status().code() == mugshot::StatusCode::kInvalidArgument);
    return 0;
  }
  FUZZ_CHECK(pts->xyz.size() == size_t{count} * 3);
  FUZZ_CHECK(pts->rgb.empty() || pts->rgb.size() == size_t{count} * 3);

  bool exact = true;
  for (float v : pts->xyz) {
    if (!(std::fabs(static_cast<double>(v) / quantum) < double{1 << 20})) {
      exact = false;
      break;
    }
  }
  if (exact) {
    auto bytes = EncodeCluster(*pts, quantum);
    FUZZ_CHECK(bytes.ok());
    auto again = DecodeCluster(*bytes, count, quantum, limits);
    FUZZ_CHECK(again.ok());
    FUZZ_CHECK(again->xyz == pts->xyz);
    FUZZ_CHECK(again->rgb == pts->rgb);
  }
  return 0;
}
