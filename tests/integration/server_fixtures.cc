// Writes the synthetic payloads of synthetic.h, encoded with mugshot::wire,
// into a folder for python_client_test.py (Python has no zstd module on
// Debian by default, and the test should not depend on the codec layout):
//   box_a.cluster, box_b.cluster   packed cluster blobs
//   scene.depth                    zstd depth of a 160x120 scene
//   fixtures.json                  point counts, quantum, plane, intrinsics
// Usage: mugshot_server_fixtures OUT_DIR
#include <cstdio>
#include <fstream>
#include <string>

#include "mugshot/wire/codec.h"
#include "synthetic.h"

namespace {

bool Write(const std::string& path, const std::string& bytes) {
  std::ofstream f(path, std::ios::binary);
  f.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  return static_cast<bool>(f);
}

}  // namespace

int main(int argc, char** argv) {
  using mugshot::testing::MakeBoxCluster;
  using mugshot::testing::Rgb;
  if (argc != 2) {
    std::fprintf(stderr, "usage: %s OUT_DIR\n", argv[0]);
    return 2;
  }
  const std::string dir = argv[1];
  const auto a = MakeBoxCluster(0.12f, 0.15f, 0.08f, Rgb{200, 40, 30});
  const auto b = MakeBoxCluster(0.25f, 0.05f, 0.18f, Rgb{30, 60, 200});
  auto blob_a = mugshot::wire::EncodeCluster(a, 0.001f);
  auto blob_b = mugshot::wire::EncodeCluster(b, 0.001f);
  const auto frame = mugshot::testing::MakeSceneFrame(160, 120);
  auto depth = mugshot::wire::EncodeDepth(frame.depth,
                                          mugshot::wire::DepthCodec::kZstd);
  if (!blob_a.ok() || !blob_b.ok() || !depth.ok()) {
    std::fprintf(stderr, "encoding failed\n");
    return 1;
  }
  const Eigen::Vector4f p = mugshot::testing::ScenePlane();
  char json[1024];
  std::snprintf(
      json, sizeof json,
      "{\"box_a\": {\"point_count\": %zu, \"quantum_m\": 0.001},\n"
      " \"box_b\": {\"point_count\": %zu, \"quantum_m\": 0.001},\n"
      " \"plane\": [%.9g, %.9g, %.9g, %.9g],\n"
      " \"scene\": {\"width\": %u, \"height\": %u, \"fx\": %.9g, \"fy\": %.9g,"
      " \"cx\": %.9g, \"cy\": %.9g, \"depth_unit_m\": %.9g}}\n",
      a.size(), b.size(), p[0], p[1], p[2], p[3], frame.depth.width,
      frame.depth.height, frame.intrinsics.fx, frame.intrinsics.fy,
      frame.intrinsics.cx, frame.intrinsics.cy, frame.depth_unit_m);
  if (!Write(dir + "/box_a.cluster", *blob_a) ||
      !Write(dir + "/box_b.cluster", *blob_b) ||
      !Write(dir + "/scene.depth", *depth) ||
      !Write(dir + "/fixtures.json", json)) {
    std::fprintf(stderr, "cannot write to %s\n", dir.c_str());
    return 1;
  }
  return 0;
}
