// Wire encode + decode of a real Kinect VGA RGB-D frame, per codec, against
// PCL's OctreePointCloudCompression of the same frame in the same process.
// Counters: bytes (payload size), encode_ms and decode_ms (per iteration).
#include <benchmark/benchmark.h>
#include <pcl/compression/octree_pointcloud_compression.h>

#include <chrono>
#include <cstdio>
#include <sstream>

#include "bench_common.h"
#include "mugshot/wire/codec.h"

namespace mugshot::bench {
namespace {

using Clock = std::chrono::steady_clock;
double Ms(Clock::duration d) {
  return std::chrono::duration<double, std::milli>(d).count();
}

struct Frames {
  std::vector<wire::OrganizedFrame> frames;
  std::vector<pcl::PointCloud<pcl::PointXYZRGBA>::Ptr> clouds;
};

const Frames& GetFrames(bool tiny) {
  static Frames* f = [tiny] {
    auto* out = new Frames;
    const auto files = ListFiles(
        DataDir() + "/pcl-scenes/grabber_sequences/pcd", ".pcd");
    for (const std::string& p : files) {
      pcl::PointCloud<pcl::PointXYZRGBA>::Ptr c(
          new pcl::PointCloud<pcl::PointXYZRGBA>);
      if (pcl::io::loadPCDFile(p, *c) != 0) continue;
      const std::size_t n = c->size();
      std::vector<float> xyz(3 * n);
      std::vector<uint8_t> rgb(3 * n);
      for (std::size_t i = 0; i < n; ++i) {
        xyz[3 * i] = (*c)[i].x;
        xyz[3 * i + 1] = (*c)[i].y;
        xyz[3 * i + 2] = (*c)[i].z;
        rgb[3 * i] = (*c)[i].r;
        rgb[3 * i + 1] = (*c)[i].g;
        rgb[3 * i + 2] = (*c)[i].b;
      }
      auto frame = wire::FrameFromOrganizedPoints(xyz.data(), rgb.data(),
                                                  c->width, c->height, 0.001f);
      if (!frame.ok()) {
        std::fprintf(stderr, "FrameFromOrganizedPoints(%s): %s\n", p.c_str(),
                     frame.status().ToString().c_str());
        continue;
      }
      out->frames.push_back(std::move(frame).value());
      out->clouds.push_back(c);
      if (tiny) break;
    }
    return out;
  }();
  return *f;
}

void BM_Depth(benchmark::State& state, wire::DepthCodec codec, bool tiny) {
  const Frames& f = GetFrames(tiny);
  if (f.frames.empty()) return state.SkipWithError("no grabber frames");
  double enc = 0, dec = 0, bytes = 0;
  std::size_t i = 0;
  for (auto _ : state) {
    const wire::OrganizedFrame& fr = f.frames[i++ % f.frames.size()];
    auto t0 = Clock::now();
    auto e = wire::EncodeDepth(fr.depth, codec);
    auto t1 = Clock::now();
    if (!e.ok()) return state.SkipWithError(e.status().ToString().c_str());
    auto d = wire::DecodeDepth(*e, codec, fr.depth.width, fr.depth.height);
    auto t2 = Clock::now();
    if (!d.ok()) return state.SkipWithError(d.status().ToString().c_str());
    if (d->data != fr.depth.data) return state.SkipWithError("lossy depth");
    enc += Ms(t1 - t0);
    dec += Ms(t2 - t1);
    bytes += e->size();
  }
  const double n = static_cast<double>(state.iterations());
  state.counters["bytes"] = bytes / n;
  state.counters["encode_ms"] = enc / n;
  state.counters["decode_ms"] = dec / n;
}

void BM_Color(benchmark::State& state, wire::ColorCodec codec, bool tiny) {
  const Frames& f = GetFrames(tiny);
  if (f.frames.empty()) return state.SkipWithError("no grabber frames");
  double enc = 0, dec = 0, bytes = 0;
  std::size_t i = 0;
  for (auto _ : state) {
    const wire::OrganizedFrame& fr = f.frames[i++ % f.frames.size()];
    auto t0 = Clock::now();
    auto e = wire::EncodeColor(fr.color, codec, 90);
    auto t1 = Clock::now();
    if (!e.ok()) return state.SkipWithError(e.status().ToString().c_str());
    auto d = wire::DecodeColor(*e, codec, fr.color.width, fr.color.height);
    auto t2 = Clock::now();
    if (!d.ok()) return state.SkipWithError(d.status().ToString().c_str());
    enc += Ms(t1 - t0);
    dec += Ms(t2 - t1);
    bytes += e->size();
  }
  const double n = static_cast<double>(state.iterations());
  state.counters["bytes"] = bytes / n;
  state.counters["encode_ms"] = enc / n;
  state.counters["decode_ms"] = dec / n;
}

// A whole frame as the client sends it: depth + colour.
void BM_Frame(benchmark::State& state, wire::DepthCodec dc,
              wire::ColorCodec cc, bool tiny) {
  const Frames& f = GetFrames(tiny);
  if (f.frames.empty()) return state.SkipWithError("no grabber frames");
  double enc = 0, dec = 0, bytes = 0;
  std::size_t i = 0;
  for (auto _ : state) {
    const wire::OrganizedFrame& fr = f.frames[i++ % f.frames.size()];
    auto t0 = Clock::now();
    auto ed = wire::EncodeDepth(fr.depth, dc);
    auto ec = wire::EncodeColor(fr.color, cc, 90);
    auto t1 = Clock::now();
    if (!ed.ok() || !ec.ok()) return state.SkipWithError("encode failed");
    auto dd = wire::DecodeDepth(*ed, dc, fr.depth.width, fr.depth.height);
    auto dcol = wire::DecodeColor(*ec, cc, fr.color.width, fr.color.height);
    auto t2 = Clock::now();
    if (!dd.ok() || !dcol.ok()) return state.SkipWithError("decode failed");
    enc += Ms(t1 - t0);
    dec += Ms(t2 - t1);
    bytes += ed->size() + ec->size();
  }
  const double n = static_cast<double>(state.iterations());
  state.counters["bytes"] = bytes / n;
  state.counters["encode_ms"] = enc / n;
  state.counters["decode_ms"] = dec / n;
}

// Baseline. A fresh encoder/decoder per frame: PCL's codec is stateful and
// would otherwise send P-frames (differences to the previous frame), which
// for a repeated frame measures nothing.
void BM_Octree(benchmark::State& state,
               pcl::io::compression_Profiles_e profile, double point_res,
               unsigned char color_bits, bool tiny) {
  const Frames& f = GetFrames(tiny);
  if (f.clouds.empty()) return state.SkipWithError("no grabber frames");
  double enc = 0, dec = 0, bytes = 0;
  std::size_t i = 0;
  for (auto _ : state) {
    const auto& cloud = f.clouds[i++ % f.clouds.size()];
    auto t0 = Clock::now();
    pcl::io::OctreePointCloudCompression<pcl::PointXYZRGBA> encoder(
        profile, false, point_res, 0.01, false, 30, true, color_bits);
    std::stringstream stream;
    encoder.encodePointCloud(cloud, stream);
    auto t1 = Clock::now();
    const std::string payload = stream.str();
    pcl::io::OctreePointCloudCompression<pcl::PointXYZRGBA> decoder;
    pcl::PointCloud<pcl::PointXYZRGBA>::Ptr out(
        new pcl::PointCloud<pcl::PointXYZRGBA>);
    std::stringstream in(payload);
    decoder.decodePointCloud(in, out);
    auto t2 = Clock::now();
    benchmark::DoNotOptimize(out->size());
    enc += Ms(t1 - t0);
    dec += Ms(t2 - t1);
    bytes += payload.size();
  }
  const double n = static_cast<double>(state.iterations());
  state.counters["bytes"] = bytes / n;
  state.counters["encode_ms"] = enc / n;
  state.counters["decode_ms"] = dec / n;
}

}  // namespace
}  // namespace mugshot::bench

int main(int argc, char** argv) {
  using namespace mugshot;  // NOLINT: a .cc main
  using wire::ColorCodec;
  using wire::DepthCodec;
  const bool tiny = bench::ConsumeTinyFlag(&argc, argv);
  auto reg = [](const std::string& name, auto fn, auto... args) {
    benchmark::RegisterBenchmark(name.c_str(), fn, args...)
        ->Unit(benchmark::kMillisecond);
  };
  reg("wire/depth/rvl", bench::BM_Depth, DepthCodec::kRvl, tiny);
  reg("wire/depth/zstd", bench::BM_Depth, DepthCodec::kZstd, tiny);
  reg("wire/color/jpeg90", bench::BM_Color, ColorCodec::kJpeg, tiny);
  reg("wire/color/png", bench::BM_Color, ColorCodec::kPng, tiny);
  reg("wire/color/zstd", bench::BM_Color, ColorCodec::kZstd, tiny);
  reg("wire/frame/rvl+jpeg90", bench::BM_Frame, DepthCodec::kRvl,
      ColorCodec::kJpeg, tiny);
  reg("wire/frame/rvl+png", bench::BM_Frame, DepthCodec::kRvl,
      ColorCodec::kPng, tiny);
  reg("wire/frame/zstd+zstd", bench::BM_Frame, DepthCodec::kZstd,
      ColorCodec::kZstd, tiny);
  // Baselines: 1 mm points with 8-bit colour (the closest PCL gets to our
  // lossless 1 mm depth + real colour) and PCL's default online profile.
  reg("wire/baseline/octree_1mm_rgb8", bench::BM_Octree,
      pcl::io::MANUAL_CONFIGURATION, 0.001, static_cast<unsigned char>(8),
      tiny);
  reg("wire/baseline/octree_med_res_online", bench::BM_Octree,
      pcl::io::MED_RES_ONLINE_COMPRESSION_WITH_COLOR, 0.001,
      static_cast<unsigned char>(6), tiny);
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
