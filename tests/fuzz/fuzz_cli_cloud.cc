// Fuzzes the CLI's point-cloud loader, cli::LoadCloudFile (client/cli/
// input.h), which hands .pcd / .ply files to PCL's readers and the result to
// the PCL adapter. Built twice: MUGSHOT_FUZZ_EXT "pcd" and "ply".
//
// Input: the whole file. PCL's readers only read paths, so each input is
// written to a per-process temporary file with the right extension.
//
// Note: PCL itself is the system's uninstrumented build, so libFuzzer gets
// coverage only from the header-only parts (pcl/conversions.h, the PLY
// parser templates) and our code; ASan still catches crashes, leaks and
// overflows through intercepted libc calls (memcpy, strings) inside PCL.
//
// Contract checked on success: a frame has width*height depth values and
// colour of the same size (or none); a cluster has only finite points and
// 3 rgb bytes per point.
#include <unistd.h>

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <system_error>
#include <variant>

#include "fuzz_util.h"
#include "input.h"

#ifndef MUGSHOT_FUZZ_EXT
#error "define MUGSHOT_FUZZ_EXT to pcd or ply"
#endif

namespace {

// One file per process, removed at exit; fuzzing jobs may run in parallel.
class TempFile {
 public:
  TempFile() {
    std::error_code ec;
    dir_ = std::filesystem::temp_directory_path(ec) /
           ("mugshot_fuzz_" + std::to_string(::getpid()));
    std::filesystem::create_directories(dir_, ec);
    path_ = (dir_ / ("input." MUGSHOT_FUZZ_EXT)).string();
  }
  ~TempFile() {
    std::error_code ec;
    std::filesystem::remove_all(dir_, ec);
  }
  const std::string& Write(const uint8_t* data, size_t size) {
    std::FILE* f = std::fopen(path_.c_str(), "wb");
    if (f == nullptr) mugshot::fuzz::Fail(__FILE__, __LINE__, "temp file");
    if (size != 0 && std::fwrite(data, 1, size, f) != size) {
      mugshot::fuzz::Fail(__FILE__, __LINE__, "write temp file");
    }
    std::fclose(f);
    return path_;
  }

 private:
  std::filesystem::path dir_;
  std::string path_;
};

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace mugshot;
  static TempFile file;

  auto in = cli::LoadCloudFile(file.Write(data, size),
                               client::PclAdapterOptions{});
  if (std::getenv("MUGSHOT_FUZZ_VERBOSE")) {
    std::fprintf(stderr, "LoadCloudFile: %s\n",
                 in.ok() ? "ok" : in.status().ToString().c_str());
  }
  if (!in.ok()) {
    FUZZ_REJECTED("LoadCloudFile");
    // kFailedPrecondition: parses, but holds no x y z (input.h).
    FUZZ_CHECK(in.status().code() == StatusCode::kInvalidArgument ||
               in.status().code() == StatusCode::kFailedPrecondition);
    return 0;
  }
  if (const auto* f = std::get_if<client::RgbdInput>(&in->data)) {
    FUZZ_CHECK(f->depth.width > 0 && f->depth.height > 0);
    FUZZ_CHECK(f->depth.data.size() ==
               size_t{f->depth.width} * f->depth.height);
    FUZZ_CHECK(f->color.rgb.empty() ||
               f->color.rgb.size() == f->depth.data.size() * 3);
  } else {
    const auto& c = std::get<client::ClusterInput>(in->data);
    FUZZ_CHECK(c.points.size() >= 1);
    FUZZ_CHECK(c.points.xyz.size() % 3 == 0);
    FUZZ_CHECK(c.points.rgb.size() == c.points.xyz.size());
    for (float v : c.points.xyz) FUZZ_CHECK(std::isfinite(v));
  }
  return 0;
}
