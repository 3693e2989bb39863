// Round trips and hostile-input tests for the mugshot wire codecs.
#include <gtest/gtest.h>
#include <zstd.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <new>
#include <random>
#include <string>
#include <vector>

#include "mugshot/wire/codec.h"
#include "test_data.h"
#include "tiff_frames.h"

// --- allocation watch
// --------------------------------------------------------- Replacing global
// operator new lets the hostile-input tests assert that no decoder allocates
// more than a bound before it rejects a payload. (zstd's own contexts use
// malloc and are bounded by the library.)
namespace {
std::atomic<bool> g_watch{false};
std::atomic<size_t> g_largest{0};
void* Allocate(size_t n) {
  if (g_watch.load(std::memory_order_relaxed)) {
    size_t prev = g_largest.load(std::memory_order_relaxed);
    while (n > prev && !g_largest.compare_exchange_weak(prev, n)) {
    }
  }
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
}  // namespace

void* operator new(size_t n) { return Allocate(n); }
void* operator new[](size_t n) { return Allocate(n); }
void* operator new(size_t n, const std::nothrow_t&) noexcept {
  try {
    return Allocate(n);
  } catch (...) {
    return nullptr;
  }
}
void* operator new[](size_t n, const std::nothrow_t&) noexcept {
  try {
    return Allocate(n);
  } catch (...) {
    return nullptr;
  }
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, size_t) noexcept { std::free(p); }
void operator delete[](void* p, size_t) noexcept { std::free(p); }

namespace mugshot::wire {
namespace {

// Scope in which the largest single operator-new allocation is recorded.
class AllocationWatch {
 public:
  AllocationWatch() {
    g_largest = 0;
    g_watch = true;
  }
  ~AllocationWatch() { g_watch = false; }
  size_t largest() const { return g_largest.load(); }
};

double Psnr(const std::vector<uint8_t>& a, const std::vector<uint8_t>& b) {
  double se = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    const double d = static_cast<double>(a[i]) - b[i];
    se += d * d;
  }
  const double mse = se / a.size();
  return mse == 0 ? 99.0 : 10.0 * std::log10(255.0 * 255.0 / mse);
}

double Ms(std::chrono::steady_clock::duration d) {
  return std::chrono::duration<double, std::milli>(d).count();
}

// Small deterministic frame with Kinect-like structure: smooth surfaces,
// holes and edges.
DepthImage SyntheticDepth(uint32_t w, uint32_t h, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> noise(-2, 2);
  DepthImage d{w, h, std::vector<uint16_t>(size_t{w} * h)};
  for (uint32_t y = 0; y < h; ++y) {
    for (uint32_t x = 0; x < w; ++x) {
      int v =
          800 + 3 * static_cast<int>(y) + (x > w / 2 ? 400 : 0) + noise(rng);
      if ((x * 7 + y * 3) % 23 == 0 || (x < 4 && y < 10)) v = 0;
      d.data[size_t{y} * w + x] = static_cast<uint16_t>(v);
    }
  }
  return d;
}

ColorImage SyntheticColor(uint32_t w, uint32_t h, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> noise(0, 7);
  ColorImage c{w, h, std::vector<uint8_t>(size_t{w} * h * 3)};
  for (uint32_t y = 0; y < h; ++y) {
    for (uint32_t x = 0; x < w; ++x) {
      uint8_t* p = &c.rgb[(size_t{y} * w + x) * 3];
      p[0] = static_cast<uint8_t>(x * 4 + noise(rng));
      p[1] = static_cast<uint8_t>(y * 5 + noise(rng));
      p[2] = static_cast<uint8_t>(((x / 8 + y / 8) % 2) * 200 + noise(rng));
    }
  }
  return c;
}

constexpr DepthCodec kDepthCodecs[] = {DepthCodec::kRvl, DepthCodec::kZstd};
constexpr ColorCodec kLosslessColor[] = {ColorCodec::kPng, ColorCodec::kZstd};
constexpr ColorCodec kColorCodecs[] = {ColorCodec::kJpeg, ColorCodec::kPng,
                                       ColorCodec::kZstd};

const char* Name(DepthCodec c) {
  return c == DepthCodec::kRvl ? "rvl" : "zstd";
}
const char* Name(ColorCodec c) {
  switch (c) {
    case ColorCodec::kNone:
      return "none";
    case ColorCodec::kJpeg:
      return "jpeg";
    case ColorCodec::kPng:
      return "png";
    case ColorCodec::kZstd:
      return "zstd";
  }
  return "?";
}

// --- real Kinect frames
// ------------------------------------------------------------

TEST(WireRealFrames, KinectTiffRoundTrips) {
  MUGSHOT_REQUIRE_DATA(kTiffDir);
  using Clock = std::chrono::steady_clock;
  for (const char* frame : kFrames) {
    SCOPED_TRACE(frame);
    const DepthImage depth = LoadDepth(frame);
    const ColorImage color = LoadColor(frame);
    ASSERT_EQ(depth.width, 640u);
    ASSERT_EQ(depth.height, 480u);
    ASSERT_EQ(color.width, 640u);
    ASSERT_EQ(color.height, 480u);
    size_t nonzero = 0;
    for (uint16_t v : depth.data) nonzero += v != 0;
    ASSERT_GT(nonzero, depth.data.size() / 2) << "depth TIFF looks empty";

    auto t0 = Clock::now();
    auto rvl = EncodeDepth(depth, DepthCodec::kRvl);
    auto t1 = Clock::now();
    ASSERT_TRUE(rvl.ok()) << rvl.status();
    auto jpeg = EncodeColor(color, ColorCodec::kJpeg, 90);
    auto t2 = Clock::now();
    ASSERT_TRUE(jpeg.ok()) << jpeg.status();
    auto zdepth = EncodeDepth(depth, DepthCodec::kZstd);
    auto t3 = Clock::now();
    ASSERT_TRUE(zdepth.ok()) << zdepth.status();
    auto png = EncodeColor(color, ColorCodec::kPng);
    auto t4 = Clock::now();
    ASSERT_TRUE(png.ok()) << png.status();
    auto zcolor = EncodeColor(color, ColorCodec::kZstd);
    auto t5 = Clock::now();
    ASSERT_TRUE(zcolor.ok()) << zcolor.status();

    auto d0 = Clock::now();
    auto rvl_back = DecodeDepth(*rvl, DepthCodec::kRvl, 640, 480);
    auto d1 = Clock::now();
    auto jpeg_back = DecodeColor(*jpeg, ColorCodec::kJpeg, 640, 480);
    auto d2 = Clock::now();
    auto zdepth_back = DecodeDepth(*zdepth, DepthCodec::kZstd, 640, 480);
    auto d3 = Clock::now();
    auto png_back = DecodeColor(*png, ColorCodec::kPng, 640, 480);
    auto d4 = Clock::now();
    auto zcolor_back = DecodeColor(*zcolor, ColorCodec::kZstd, 640, 480);
    auto d5 = Clock::now();

    ASSERT_TRUE(rvl_back.ok()) << rvl_back.status();
    ASSERT_TRUE(zdepth_back.ok()) << zdepth_back.status();
    ASSERT_TRUE(jpeg_back.ok()) << jpeg_back.status();
    ASSERT_TRUE(png_back.ok()) << png_back.status();
    ASSERT_TRUE(zcolor_back.ok()) << zcolor_back.status();
    EXPECT_TRUE(rvl_back->data == depth.data) << "rvl depth not lossless";
    EXPECT_TRUE(zdepth_back->data == depth.data) << "zstd depth not lossless";
    EXPECT_TRUE(png_back->rgb == color.rgb) << "png colour not lossless";
    EXPECT_TRUE(zcolor_back->rgb == color.rgb) << "zstd colour not lossless";
    const double psnr = Psnr(jpeg_back->rgb, color.rgb);
    EXPECT_GT(psnr, 33.0) << "jpeg q90 PSNR too low";
    // Raw depth is 614400 B; both lossless depth codecs must beat 2:1 on a
    // real frame or they are not worth sending.
    EXPECT_LT(rvl->size(), 640u * 480u);
    EXPECT_LT(zdepth->size(), 640u * 480u);
    EXPECT_LT(jpeg->size(), png->size());

    // How much zstd adds on top of RVL: the flag bit and the frame content
    // size tell the raw RVL stream length.
    size_t rvl_raw = rvl->size() - 16;
    if ((*rvl)[5] & 1) {
      rvl_raw = ZSTD_getFrameContentSize(rvl->data() + 16, rvl->size() - 16);
    }
    std::printf(
        "[figure] wire VGA frame %s: depth rvl=%zu B zstd=%zu B, color "
        "jpeg90=%zu B png=%zu B zstd=%zu B; encode %.1f ms decode %.1f ms "
        "(rvl+jpeg90)\n",
        frame, rvl->size(), zdepth->size(), jpeg->size(), png->size(),
        zcolor->size(), Ms(t2 - t0), Ms(d2 - d0));
    std::printf(
        "[figure] wire VGA frame %s detail: raw depth 614400 B, rvl stream "
        "%zu B -> %zu B with zstd-1 on top; jpeg90 PSNR %.2f dB; "
        "encode ms rvl=%.1f jpeg=%.1f zstd-depth=%.1f png=%.1f "
        "zstd-color=%.1f; decode ms rvl=%.1f jpeg=%.1f zstd-depth=%.1f "
        "png=%.1f zstd-color=%.1f\n",
        frame, rvl_raw, rvl->size() - 16, psnr, Ms(t1 - t0), Ms(t2 - t1),
        Ms(t3 - t2), Ms(t4 - t3), Ms(t5 - t4), Ms(d1 - d0), Ms(d2 - d1),
        Ms(d3 - d2), Ms(d4 - d3), Ms(d5 - d4));
  }
}

TEST(WireRealFrames, KinectClusterFromDepth) {
  MUGSHOT_REQUIRE_DATA(kTiffDir);
  const DepthImage depth = LoadDepth(kFrames[0]);
  const ColorImage color = LoadColor(kFrames[0]);
  Intrinsics k{525.0f, 525.0f, 320.0f, 240.0f};  // from the data's XML
  auto organized = PointsFromFrame(depth, color, k, 0.001f);
  ASSERT_TRUE(organized.ok()) << organized.status();
  Points pts;
  for (size_t i = 0; i < organized->size(); ++i) {
    if (!std::isfinite(organized->xyz[3 * i + 2])) continue;
    for (int c = 0; c < 3; ++c) {
      pts.xyz.push_back(organized->xyz[3 * i + c]);
      pts.rgb.push_back(organized->rgb[3 * i + c]);
    }
  }
  ASSERT_GT(pts.size(), 100000u);
  auto enc = EncodeCluster(pts, 0.001f);
  ASSERT_TRUE(enc.ok()) << enc.status();
  auto dec = DecodeCluster(*enc, static_cast<uint32_t>(pts.size()), 0.001f);
  ASSERT_TRUE(dec.ok()) << dec.status();
  ASSERT_EQ(dec->xyz.size(), pts.xyz.size());
  double worst = 0;
  for (size_t i = 0; i < pts.xyz.size(); ++i) {
    worst = std::max(worst, std::abs(double{dec->xyz[i]} - pts.xyz[i]));
  }
  EXPECT_LE(worst, 0.0005 + 1e-6);
  EXPECT_TRUE(dec->rgb == pts.rgb);
  std::printf(
      "[figure] wire cluster %s: %zu points -> %zu B (%.2f B/point, raw "
      "xyz+rgb %zu B), max error %.3f mm at 1 mm quantum\n",
      kFrames[0], pts.size(), enc->size(), double(enc->size()) / pts.size(),
      pts.size() * 15, worst * 1000);
}

// --- synthetic round trips
// ------------------------------------------------------

TEST(WireDepth, EdgeValueRoundTrips) {
  std::vector<DepthImage> cases;
  cases.push_back({1, 1, {0}});
  cases.push_back({1, 1, {65535}});
  cases.push_back({7, 3, std::vector<uint16_t>(21, 0)});
  cases.push_back({5, 4, std::vector<uint16_t>(20, 65535)});
  DepthImage alt{33, 9, {}};  // maximal deltas and single-pixel runs
  for (int i = 0; i < 33 * 9; ++i)
    alt.data.push_back(i % 3 == 0 ? 0 : (i % 2 ? 65535 : 1));
  cases.push_back(alt);
  DepthImage rnd{64, 48, {}};
  std::mt19937 rng(7);
  for (int i = 0; i < 64 * 48; ++i)
    rnd.data.push_back(static_cast<uint16_t>(rng()));
  cases.push_back(rnd);
  cases.push_back(SyntheticDepth(64, 48, 3));
  for (const auto& d : cases) {
    for (DepthCodec codec : kDepthCodecs) {
      SCOPED_TRACE(std::string(Name(codec)) + " " + std::to_string(d.width) +
                   "x" + std::to_string(d.height));
      auto enc = EncodeDepth(d, codec);
      ASSERT_TRUE(enc.ok()) << enc.status();
      auto dec = DecodeDepth(*enc, codec, d.width, d.height);
      ASSERT_TRUE(dec.ok()) << dec.status();
      EXPECT_EQ(dec->width, d.width);
      EXPECT_EQ(dec->height, d.height);
      EXPECT_TRUE(dec->data == d.data);
      // Deterministic: same input, same bytes.
      EXPECT_EQ(*EncodeDepth(d, codec), *enc);
    }
  }
}

TEST(WireDepth, EncoderRejectsInconsistentInput) {
  for (DepthCodec codec : kDepthCodecs) {
    EXPECT_EQ(EncodeDepth({0, 0, {}}, codec).status().code(),
              StatusCode::kInvalidArgument);
    EXPECT_EQ(
        EncodeDepth({4, 4, std::vector<uint16_t>(15)}, codec).status().code(),
        StatusCode::kInvalidArgument);
  }
}

TEST(WireColor, SyntheticRoundTrips) {
  const ColorImage c = SyntheticColor(61, 37, 5);  // odd sizes for 4:2:0
  for (ColorCodec codec : kLosslessColor) {
    auto enc = EncodeColor(c, codec);
    ASSERT_TRUE(enc.ok()) << enc.status();
    auto dec = DecodeColor(*enc, codec, 61, 37);
    ASSERT_TRUE(dec.ok()) << dec.status();
    EXPECT_TRUE(dec->rgb == c.rgb) << Name(codec);
  }
  auto jpeg = EncodeColor(c, ColorCodec::kJpeg, 95);
  ASSERT_TRUE(jpeg.ok());
  auto back = DecodeColor(*jpeg, ColorCodec::kJpeg, 61, 37);
  ASSERT_TRUE(back.ok()) << back.status();
  // The synthetic image is adversarial for 4:2:0 (per-pixel noise, hard
  // chroma edges); this only proves it decodes to the same picture. The
  // quality bar is on the real frames.
  EXPECT_GT(Psnr(back->rgb, c.rgb), 20.0);

  auto none = EncodeColor(c, ColorCodec::kNone);
  ASSERT_TRUE(none.ok());
  EXPECT_TRUE(none->empty());
  auto none_back = DecodeColor("", ColorCodec::kNone, 61, 37);
  ASSERT_TRUE(none_back.ok());
  EXPECT_TRUE(none_back->rgb.empty());
  EXPECT_EQ(DecodeColor("x", ColorCodec::kNone, 61, 37).status().code(),
            StatusCode::kInvalidArgument);
}

TEST(WireColor, EncoderRejectsInconsistentInput) {
  const ColorImage c = SyntheticColor(8, 8, 1);
  EXPECT_EQ(EncodeColor(c, ColorCodec::kJpeg, 0).status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(EncodeColor(c, ColorCodec::kJpeg, 101).status().code(),
            StatusCode::kInvalidArgument);
  ColorImage bad = c;
  bad.rgb.pop_back();
  for (ColorCodec codec : kColorCodecs) {
    EXPECT_EQ(EncodeColor(bad, codec).status().code(),
              StatusCode::kInvalidArgument);
  }
}

// --- clusters
// -------------------------------------------------------------------

Points RandomCluster(size_t n, uint32_t seed, bool color) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> step(0.0f, 0.002f);
  std::uniform_int_distribution<int> byte(0, 255);
  Points p;
  float x = 0.3f, y = -0.1f, z = 1.2f;
  for (size_t i = 0; i < n; ++i) {
    x += step(rng);
    y += step(rng);
    z += step(rng);
    p.xyz.insert(p.xyz.end(), {x, y, z});
    if (color) {
      for (int c = 0; c < 3; ++c)
        p.rgb.push_back(static_cast<uint8_t>(byte(rng)));
    }
  }
  return p;
}

TEST(WireCluster, RoundTripWithinHalfQuantum) {
  for (float quantum : {0.001f, 0.005f, 0.0001f}) {
    for (bool color : {true, false}) {
      const Points p = RandomCluster(5000, 11, color);
      auto enc = EncodeCluster(p, quantum);
      ASSERT_TRUE(enc.ok()) << enc.status();
      auto dec = DecodeCluster(*enc, 5000, quantum);
      ASSERT_TRUE(dec.ok()) << dec.status();
      ASSERT_EQ(dec->size(), 5000u);
      for (size_t i = 0; i < p.xyz.size(); ++i) {
        ASSERT_NEAR(dec->xyz[i], p.xyz[i], quantum / 2 + 1e-6) << i;
      }
      EXPECT_TRUE(dec->rgb == p.rgb);
      // Canonical: same points, same bytes, same hash; re-encoding the
      // decoded points reproduces the payload.
      auto again = EncodeCluster(p, quantum);
      EXPECT_EQ(*again, *enc);
      EXPECT_EQ(ContentHash(*again), ContentHash(*enc));
      EXPECT_EQ(*EncodeCluster(*dec, quantum), *enc);
    }
  }
}

TEST(WireCluster, ExtremesAndEmpty) {
  Points p;
  const float q = 0.001f;
  p.xyz = {2.0e6f,  -2.0e6f, 0.0f,
           -2.0e6f, 2.0e6f,  1e-4f};  // ~2^31 quanta apart
  p.rgb = {0, 255, 1, 255, 0, 254};
  auto enc = EncodeCluster(p, q);
  ASSERT_TRUE(enc.ok()) << enc.status();
  auto dec = DecodeCluster(*enc, 2, q);
  ASSERT_TRUE(dec.ok()) << dec.status();
  for (size_t i = 0; i < 6; ++i) EXPECT_NEAR(dec->xyz[i], p.xyz[i], 0.25f) << i;
  EXPECT_TRUE(dec->rgb == p.rgb);

  auto empty = EncodeCluster(Points{}, q);
  ASSERT_TRUE(empty.ok()) << empty.status();
  auto empty_back = DecodeCluster(*empty, 0, q);
  ASSERT_TRUE(empty_back.ok()) << empty_back.status();
  EXPECT_EQ(empty_back->size(), 0u);
}

TEST(WireCluster, EncoderRejectsBadInput) {
  Points p = RandomCluster(10, 1, true);
  EXPECT_EQ(EncodeCluster(p, 0.0f).status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(EncodeCluster(p, -1.0f).status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(EncodeCluster(p, NAN).status().code(),
            StatusCode::kInvalidArgument);
  Points nan = p;
  nan.xyz[4] = NAN;
  EXPECT_EQ(EncodeCluster(nan, 0.001f).status().code(),
            StatusCode::kInvalidArgument);
  Points far = p;
  far.xyz[0] = 3.0e6f;  // 3e9 quanta at 1 mm
  EXPECT_EQ(EncodeCluster(far, 0.001f).status().code(),
            StatusCode::kInvalidArgument);
  Points odd = p;
  odd.xyz.pop_back();
  EXPECT_EQ(EncodeCluster(odd, 0.001f).status().code(),
            StatusCode::kInvalidArgument);
  Points short_rgb = p;
  short_rgb.rgb.pop_back();
  EXPECT_EQ(EncodeCluster(short_rgb, 0.001f).status().code(),
            StatusCode::kInvalidArgument);
}

TEST(WireCluster, DecoderRejectsMismatchedDeclarations) {
  const Points p = RandomCluster(100, 2, true);
  auto enc = EncodeCluster(p, 0.001f);
  ASSERT_TRUE(enc.ok());
  EXPECT_EQ(DecodeCluster(*enc, 99, 0.001f).status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(DecodeCluster(*enc, 101, 0.001f).status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(DecodeCluster(*enc, 100, 0.002f).status().code(),
            StatusCode::kInvalidArgument);
  Limits small;
  small.max_cluster_points = 50;
  auto limited = DecodeCluster(*enc, 100, 0.001f, small);
  EXPECT_EQ(limited.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(limited.status().message().find("limit"), std::string::npos)
      << limited.status();
  std::string trailing = *enc + "x";
  EXPECT_EQ(DecodeCluster(trailing, 100, 0.001f).status().code(),
            StatusCode::kInvalidArgument);
}

// --- hashing
// ----------------------------------------------------------------------

TEST(WireHash, Sha256KnownVectors) {
  // FIPS 180-2 test vectors.
  EXPECT_EQ(ContentHash(""),
            "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  EXPECT_EQ(ContentHash("abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  EXPECT_EQ(ContentHash(std::string("a\0b", 3)).size(), 64u);
  EXPECT_NE(ContentHash(std::string("a\0b", 3)), ContentHash("a"));
}

// --- organized frames
// ---------------------------------------------------------------

// A pinhole cloud generated with known intrinsics: the fit must recover them.
TEST(WireOrganized, RecoversSyntheticIntrinsics) {
  const uint32_t w = 160, h = 120;
  const Intrinsics truth{200.0f, 205.0f, 81.3f, 58.7f};
  std::vector<float> xyz(size_t{w} * h * 3, NAN);
  std::vector<uint8_t> rgb(size_t{w} * h * 3);
  for (uint32_t v = 0; v < h; ++v) {
    for (uint32_t u = 0; u < w; ++u) {
      const size_t i = size_t{v} * w + u;
      rgb[3 * i] = static_cast<uint8_t>(u);
      rgb[3 * i + 1] = static_cast<uint8_t>(v);
      rgb[3 * i + 2] = 7;
      if ((u + v) % 11 == 0) continue;  // holes
      const float z = 1.0f + 0.004f * u + 0.5f * std::sin(v * 0.05f);
      xyz[3 * i] = (u - truth.cx) * z / truth.fx;
      xyz[3 * i + 1] = (v - truth.cy) * z / truth.fy;
      xyz[3 * i + 2] = z;
    }
  }
  auto frame = FrameFromOrganizedPoints(xyz.data(), rgb.data(), w, h, 0.001f);
  ASSERT_TRUE(frame.ok()) << frame.status();
  EXPECT_NEAR(frame->intrinsics.fx, truth.fx, 0.01);
  EXPECT_NEAR(frame->intrinsics.fy, truth.fy, 0.01);
  EXPECT_NEAR(frame->intrinsics.cx, truth.cx, 0.01);
  EXPECT_NEAR(frame->intrinsics.cy, truth.cy, 0.01);
  EXPECT_EQ(frame->depth.data[0], 0);     // (0,0) is a hole
  EXPECT_EQ(frame->depth.data[1], 1004);  // z = 1.004 m at 1 mm units
  EXPECT_TRUE(frame->color.rgb == rgb);

  auto pts =
      PointsFromFrame(frame->depth, frame->color, frame->intrinsics, 0.001f);
  ASSERT_TRUE(pts.ok()) << pts.status();
  ASSERT_EQ(pts->size(), size_t{w} * h);
  for (size_t i = 0; i < pts->size(); ++i) {
    if (std::isnan(xyz[3 * i])) {
      EXPECT_TRUE(std::isnan(pts->xyz[3 * i + 2]));
      continue;
    }
    for (int c = 0; c < 3; ++c)
      ASSERT_NEAR(pts->xyz[3 * i + c], xyz[3 * i + c], 0.001) << i;
  }
  EXPECT_TRUE(pts->rgb == rgb);

  auto grey =
      PointsFromFrame(frame->depth, ColorImage{}, frame->intrinsics, 0.001f);
  ASSERT_TRUE(grey.ok());
  EXPECT_EQ(grey->rgb[0], 128);
  EXPECT_EQ(grey->rgb[grey->rgb.size() - 1], 128);
}

TEST(WireOrganized, RejectsNonPinholeAndSparseClouds) {
  const uint32_t w = 64, h = 48;
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> coord(-1.0f, 1.0f);
  std::vector<float> xyz(size_t{w} * h * 3);
  for (size_t i = 0; i < xyz.size(); i += 3) {
    xyz[i] = coord(rng);
    xyz[i + 1] = coord(rng);
    xyz[i + 2] = 2.0f + coord(rng);
  }
  auto shuffled = FrameFromOrganizedPoints(xyz.data(), nullptr, w, h, 0.001f);
  EXPECT_EQ(shuffled.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(shuffled.status().message().find("pinhole"), std::string::npos)
      << shuffled.status();

  std::vector<float> sparse(size_t{w} * h * 3, NAN);
  for (int i = 0; i < 99; ++i) {
    sparse[3 * i] = 0.01f * i;
    sparse[3 * i + 1] = 0.0f;
    sparse[3 * i + 2] = 1.0f;
  }
  EXPECT_EQ(FrameFromOrganizedPoints(sparse.data(), nullptr, w, h, 0.001f)
                .status()
                .code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(
      FrameFromOrganizedPoints(xyz.data(), nullptr, w, h, 0.0f).status().code(),
      StatusCode::kInvalidArgument);
  EXPECT_EQ(FrameFromOrganizedPoints(xyz.data(), nullptr, 0, h, 0.001f)
                .status()
                .code(),
            StatusCode::kInvalidArgument);
}

TEST(WireOrganized, PointsFromFrameRejectsInconsistentInput) {
  const DepthImage d = SyntheticDepth(16, 8, 1);
  const Intrinsics k;
  EXPECT_EQ(
      PointsFromFrame(d, SyntheticColor(8, 16, 1), k, 0.001f).status().code(),
      StatusCode::kInvalidArgument);
  EXPECT_EQ(PointsFromFrame(d, ColorImage{}, Intrinsics{0, 525, 1, 1}, 0.001f)
                .status()
                .code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(PointsFromFrame(d, ColorImage{}, k, -1.0f).status().code(),
            StatusCode::kInvalidArgument);
  DepthImage bad = d;
  bad.data.pop_back();
  EXPECT_EQ(PointsFromFrame(bad, ColorImage{}, k, 0.001f).status().code(),
            StatusCode::kInvalidArgument);
}

// A caller's own point layout (here PCL's: xyz padded to 16 bytes, colour
// stored B, G, R, A) is filled in place with what PointsFromFrame returns.
TEST(WireOrganized, PointsFromFrameIntoFillsAStridedLayout) {
  struct alignas(16) PclLike {
    float x, y, z, pad;
    uint8_t b, g, r, a;
    float rest[3];
  };
  const DepthImage d = SyntheticDepth(16, 8, 5);
  const ColorImage c = SyntheticColor(16, 8, 6);
  const Intrinsics k{500.0f, 510.0f, 7.5f, 3.5f};
  auto plain = PointsFromFrame(d, c, k, 0.001f);
  ASSERT_TRUE(plain.ok()) << plain.status();
  std::vector<PclLike> pts(d.data.size(), PclLike{1, 2, 3, 4, 5, 6, 7, 8, {}});
  PointSink sink;
  sink.xyz = reinterpret_cast<unsigned char*>(&pts[0].x);
  sink.xyz_stride = sizeof(PclLike);
  sink.rgb[0] = &pts[0].r;
  sink.rgb[1] = &pts[0].g;
  sink.rgb[2] = &pts[0].b;
  sink.rgb_stride = sizeof(PclLike);
  auto finite = PointsFromFrameInto(d, c, k, 0.001f, sink);
  ASSERT_TRUE(finite.ok()) << finite.status();
  std::size_t expect_finite = 0;
  for (std::size_t i = 0; i < pts.size(); ++i) {
    const float* xyz = &plain->xyz[3 * i];
    if (std::isnan(xyz[0])) {
      EXPECT_TRUE(std::isnan(pts[i].x) && std::isnan(pts[i].y) &&
                  std::isnan(pts[i].z))
          << i;
    } else {
      ++expect_finite;
      EXPECT_EQ(pts[i].x, xyz[0]) << i;
      EXPECT_EQ(pts[i].y, xyz[1]) << i;
      EXPECT_EQ(pts[i].z, xyz[2]) << i;
    }
    EXPECT_EQ(pts[i].r, plain->rgb[3 * i]) << i;
    EXPECT_EQ(pts[i].g, plain->rgb[3 * i + 1]) << i;
    EXPECT_EQ(pts[i].b, plain->rgb[3 * i + 2]) << i;
    EXPECT_EQ(pts[i].pad, 4.0f) << i;  // bytes outside the sink untouched
    EXPECT_EQ(pts[i].a, 8) << i;
  }
  EXPECT_GT(expect_finite, 0u);
  EXPECT_LT(expect_finite, pts.size());  // the synthetic depth has holes
  EXPECT_EQ(*finite, expect_finite);
  // Bad input is refused before anything is written.
  pts.assign(pts.size(), PclLike{1, 2, 3, 4, 5, 6, 7, 8, {}});
  EXPECT_EQ(PointsFromFrameInto(d, SyntheticColor(8, 16, 1), k, 0.001f, sink)
                .status()
                .code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(pts[0].x, 1.0f);
  EXPECT_EQ(PointsFromFrameInto(d, c, k, 0.001f, PointSink{}).status().code(),
            StatusCode::kInvalidArgument);
}

// Two row ranges (as two threads fill one frame) write exactly what one call
// writes, each only its own rows, and their finite counts add up.
TEST(WireOrganized, PointsFromFrameRowsIntoSplitsTheFrame) {
  const DepthImage d = SyntheticDepth(16, 9, 5);
  const ColorImage c = SyntheticColor(16, 9, 6);
  const Intrinsics k{500.0f, 510.0f, 7.5f, 3.5f};
  auto whole = PointsFromFrame(d, c, k, 0.001f);
  ASSERT_TRUE(whole.ok()) << whole.status();
  for (uint32_t split : {0u, 1u, 4u, 8u, 9u}) {
    Points parts;
    parts.xyz.assign(whole->xyz.size(), 7.0f);
    parts.rgb.assign(whole->rgb.size(), 9);
    PointSink sink;
    sink.xyz = reinterpret_cast<unsigned char*>(parts.xyz.data());
    sink.xyz_stride = 3 * sizeof(float);
    for (int ch = 0; ch < 3; ++ch) sink.rgb[ch] = parts.rgb.data() + ch;
    sink.rgb_stride = 3;
    auto upper = PointsFromFrameRowsInto(d, c, k, 0.001f, sink, 0, split);
    ASSERT_TRUE(upper.ok()) << upper.status();
    // Only rows [0, split) were written so far.
    const std::size_t written = std::size_t{split} * d.width;
    for (std::size_t i = written; i < d.data.size(); ++i) {
      ASSERT_EQ(parts.xyz[3 * i], 7.0f) << split << " " << i;
      ASSERT_EQ(parts.rgb[3 * i], 9) << split << " " << i;
    }
    // An end past the frame is clamped.
    auto lower = PointsFromFrameRowsInto(d, c, k, 0.001f, sink, split, 1000);
    ASSERT_TRUE(lower.ok()) << lower.status();
    std::size_t finite = 0;
    for (std::size_t i = 0; i < d.data.size(); ++i) {
      if (d.data[i] != 0) ++finite;
    }
    EXPECT_EQ(*upper + *lower, finite) << split;
    EXPECT_EQ(0, std::memcmp(parts.xyz.data(), whole->xyz.data(),
                             parts.xyz.size() * sizeof(float)))
        << split;  // bit for bit, NaNs included
    EXPECT_EQ(parts.rgb, whole->rgb) << split;
    // And the lower range alone leaves the rows above it alone.
    parts.xyz.assign(whole->xyz.size(), 7.0f);
    parts.rgb.assign(whole->rgb.size(), 9);
    ASSERT_TRUE(
        PointsFromFrameRowsInto(d, c, k, 0.001f, sink, split, d.height).ok());
    for (std::size_t i = 0; i < written; ++i) {
      ASSERT_EQ(parts.xyz[3 * i], 7.0f) << split << " " << i;
      ASSERT_EQ(parts.rgb[3 * i + 2], 9) << split << " " << i;
    }
  }
}

// The back-projection is bit-identical to the per-pixel pinhole formula,
// (u - cx) * z / fx in float, NaN where the depth is 0, at widths that
// leave a partial block of pixels at the end of each row.
TEST(WireOrganized, PointsFromFrameIsThePinholeFormulaBitForBit) {
  std::mt19937 rng(1217);
  std::uniform_int_distribution<int> depth_mm(0, 4000);
  for (const uint32_t width : {1u, 7u, 8u, 9u, 13u, 640u}) {
    DepthImage d;
    d.width = width;
    d.height = 5;
    for (uint32_t i = 0; i < width * d.height; ++i) {
      const int z = depth_mm(rng);
      d.data.push_back(static_cast<uint16_t>(z < 600 ? 0 : z));
    }
    const Intrinsics k{525.3f, 519.7f, 0.5f * width - 0.3f, 2.2f};
    const float unit = 0.001f;
    auto pts = PointsFromFrame(d, ColorImage{}, k, unit);
    ASSERT_TRUE(pts.ok()) << pts.status();
    for (uint32_t v = 0; v < d.height; ++v) {
      for (uint32_t u = 0; u < width; ++u) {
        const std::size_t i = std::size_t{v} * width + u;
        const float* got = &pts->xyz[3 * i];
        if (d.data[i] == 0) {
          EXPECT_TRUE(std::isnan(got[0]) && std::isnan(got[1]) &&
                      std::isnan(got[2]))
              << width << " " << i;
          continue;
        }
        const float z = d.data[i] * unit;
        const float want[3] = {(static_cast<float>(u) - k.cx) * z / k.fx,
                               (static_cast<float>(v) - k.cy) * z / k.fy, z};
        EXPECT_EQ(std::memcmp(got, want, sizeof(want)), 0)
            << "width " << width << " pixel " << i << ": " << got[0] << " "
            << got[1] << " " << got[2];
      }
    }
  }
}

// --- hostile input
// ----------------------------------------------------------------------

constexpr uint32_t kW = 64, kH = 48;
// Bound on any single allocation while decoding a hostile 64x48 payload:
// the frame itself plus slack, far below what a bomb would ask for.
constexpr size_t kMaxSmallAlloc = 64 * 1024;

struct Payload {
  std::string name;
  std::string bytes;
  // Decodes with the declared dims; returns the status.
  std::function<Status(std::string_view, uint32_t, uint32_t)> decode;
};

// The same RVL payload with the optional zstd wrapper removed (flag bit 0
// cleared): the decoder must accept both forms.
std::string UnwrapRvl(const std::string& payload) {
  if (!(payload[5] & 1)) return payload;
  const std::string_view body = std::string_view(payload).substr(16);
  const unsigned long long n =
      ZSTD_getFrameContentSize(body.data(), body.size());
  std::string raw(n, '\0');
  EXPECT_EQ(ZSTD_decompress(raw.data(), raw.size(), body.data(), body.size()),
            n);
  std::string out = payload.substr(0, 16) + raw;
  out[5] = 0;
  return out;
}

std::vector<Payload> SmallPayloads() {
  const DepthImage d = SyntheticDepth(kW, kH, 9);
  const ColorImage c = SyntheticColor(kW, kH, 9);
  std::vector<Payload> out;
  for (DepthCodec codec : kDepthCodecs) {
    out.push_back({std::string("depth ") + Name(codec), *EncodeDepth(d, codec),
                   [codec](std::string_view b, uint32_t w, uint32_t h) {
                     return DecodeDepth(b, codec, w, h).status();
                   }});
  }
  out.push_back(
      {"depth rvl unwrapped", UnwrapRvl(out[0].bytes), out[0].decode});
  for (ColorCodec codec : kColorCodecs) {
    out.push_back({std::string("colour ") + Name(codec), *EncodeColor(c, codec),
                   [codec](std::string_view b, uint32_t w, uint32_t h) {
                     return DecodeColor(b, codec, w, h).status();
                   }});
  }
  const Points p = RandomCluster(kW * kH / 4, 9, true);
  out.push_back({"cluster", *EncodeCluster(p, 0.001f),
                 [](std::string_view b, uint32_t w, uint32_t h) {
                   return DecodeCluster(b, w * h / 4, 0.001f).status();
                 }});
  return out;
}

TEST(WireHostile, SmallPayloadsDecode) {
  for (const auto& p : SmallPayloads()) {
    EXPECT_TRUE(p.decode(p.bytes, kW, kH).ok())
        << p.name << ": " << p.decode(p.bytes, kW, kH);
  }
}

TEST(WireHostile, EveryTruncationIsRejected) {
  for (const auto& p : SmallPayloads()) {
    SCOPED_TRACE(p.name);
    AllocationWatch watch;
    for (size_t len = 0; len < p.bytes.size(); ++len) {
      const Status s =
          p.decode(std::string_view(p.bytes).substr(0, len), kW, kH);
      ASSERT_EQ(s.code(), StatusCode::kInvalidArgument)
          << "prefix " << len << "/" << p.bytes.size() << ": " << s;
      ASSERT_FALSE(s.message().empty());
    }
    EXPECT_LE(watch.largest(), kMaxSmallAlloc);
  }
}

TEST(WireHostile, TrailingBytesAreRejected) {
  for (const auto& p : SmallPayloads()) {
    // Odd lengths and whole 32-bit words (which an RVL word reader would
    // otherwise happily skip).
    for (const std::string tail :
         {std::string(1, '\0'), std::string("garbage"), std::string(4, '\0'),
          std::string("garbage!")}) {
      EXPECT_EQ(p.decode(p.bytes + tail, kW, kH).code(),
                StatusCode::kInvalidArgument)
          << p.name;
    }
  }
}

TEST(WireHostile, WrongZeroAndHugeDims) {
  const std::vector<Payload> payloads = SmallPayloads();
  for (const auto& p : payloads) {
    SCOPED_TRACE(p.name);
    if (p.name == "cluster") continue;  // no dims
    AllocationWatch watch;
    // Wrong dims, including a transposition (same pixel count) which every
    // codec with dims in its stream (rvl, jpeg, png) must catch.
    EXPECT_EQ(p.decode(p.bytes, kW / 2, kH).code(),
              StatusCode::kInvalidArgument);
    EXPECT_EQ(p.decode(p.bytes, kW, kH + 1).code(),
              StatusCode::kInvalidArgument);
    if (p.name.find("zstd") == std::string::npos) {
      EXPECT_EQ(p.decode(p.bytes, kH, kW).code(), StatusCode::kInvalidArgument);
    }
    EXPECT_EQ(p.decode(p.bytes, 0, kH).code(), StatusCode::kInvalidArgument);
    EXPECT_EQ(p.decode(p.bytes, kW, 0).code(), StatusCode::kInvalidArgument);
    const Status huge = p.decode(p.bytes, 100000, 100000);
    EXPECT_EQ(huge.code(), StatusCode::kInvalidArgument);
    EXPECT_NE(huge.message().find("limit"), std::string::npos) << huge;
    EXPECT_EQ(p.decode(p.bytes, 4096, 4096).code(),
              StatusCode::kInvalidArgument);  // > max_pixels
    EXPECT_EQ(p.decode(p.bytes, 0xFFFFFFFFu, 0xFFFFFFFFu).code(),
              StatusCode::kInvalidArgument);
    EXPECT_LE(watch.largest(), kMaxSmallAlloc);
  }
  // Caller-provided limits apply too.
  Limits tight;
  tight.max_width = 32;
  auto enc = EncodeDepth(SyntheticDepth(kW, kH, 1), DepthCodec::kRvl);
  EXPECT_EQ(DecodeDepth(*enc, DepthCodec::kRvl, kW, kH, tight).status().code(),
            StatusCode::kInvalidArgument);
}

TEST(WireHostile, MessagesSayWhatWasWrong) {
  const DepthImage d = SyntheticDepth(kW, kH, 4);
  auto zstd = EncodeDepth(d, DepthCodec::kZstd);
  auto s = DecodeDepth(*zstd, DepthCodec::kZstd, kW, kH + 2).status();
  EXPECT_NE(s.message().find(std::to_string(kW * kH * 2)), std::string::npos)
      << s;
  EXPECT_NE(s.message().find(std::to_string(kW * (kH + 2) * 2)),
            std::string::npos)
      << s;
  // An RVL stream cut at a word boundary reports how far it got.
  auto rvl = EncodeDepth(d, DepthCodec::kRvl);
  ASSERT_TRUE(rvl.ok());
  const std::string raw = UnwrapRvl(*rvl);
  ASSERT_TRUE(DecodeDepth(raw, DepthCodec::kRvl, kW, kH).ok());
  auto t =
      DecodeDepth(raw.substr(0, 16 + 400), DepthCodec::kRvl, kW, kH).status();
  EXPECT_NE(t.message().find("truncated: expected 3072 values"),
            std::string::npos)
      << t;
}

std::string ZstdOf(const std::string& data, bool content_size = true) {
  ZSTD_CCtx* c = ZSTD_createCCtx();
  ZSTD_CCtx_setParameter(c, ZSTD_c_contentSizeFlag, content_size ? 1 : 0);
  std::string out(ZSTD_compressBound(data.size()), '\0');
  const size_t n =
      ZSTD_compress2(c, out.data(), out.size(), data.data(), data.size());
  ZSTD_freeCCtx(c);
  EXPECT_FALSE(ZSTD_isError(n));
  out.resize(n);
  return out;
}

// A real bomb: `total` zero bytes streamed through zstd (the result is a few
// KiB) with the content size recorded.
std::string ZstdBomb(size_t total) {
  ZSTD_CCtx* c = ZSTD_createCCtx();
  ZSTD_CCtx_setPledgedSrcSize(c, total);
  std::vector<char> zeros(1 << 20, 0);
  std::string out;
  std::vector<char> buf(ZSTD_CStreamOutSize());
  for (size_t done = 0; done < total;) {
    const size_t chunk = std::min(zeros.size(), total - done);
    done += chunk;
    ZSTD_inBuffer in{zeros.data(), chunk, 0};
    const ZSTD_EndDirective mode = done == total ? ZSTD_e_end : ZSTD_e_continue;
    size_t left;
    do {
      ZSTD_outBuffer o{buf.data(), buf.size(), 0};
      left = ZSTD_compressStream2(c, &o, &in, mode);
      EXPECT_FALSE(ZSTD_isError(left));
      out.append(buf.data(), o.pos);
    } while (mode == ZSTD_e_end ? left != 0 : in.pos < in.size);
  }
  ZSTD_freeCCtx(c);
  return out;
}

TEST(WireHostile, ZstdBombsAreRejectedBeforeAllocation) {
  const std::string bomb = ZstdBomb(size_t{1} << 28);  // 256 MiB of zeros
  ASSERT_LT(bomb.size(), 64u * 1024);
  ASSERT_EQ(ZSTD_getFrameContentSize(bomb.data(), bomb.size()), 1ull << 28);
  // A header that lies: 1 MiB frame relabelled as 4 GiB.
  std::string liar = ZstdOf(std::string(1 << 20, '\0'));
  // Frame header descriptor: 4-byte content size field, single segment (so
  // the field starts right after the descriptor).
  ASSERT_EQ(static_cast<uint8_t>(liar[4]) >> 6, 2)
      << "expected a 4-byte FCS field";
  ASSERT_TRUE(liar[4] & 0x20) << "expected a single-segment frame";
  for (int i = 0; i < 4; ++i) liar[5 + i] = '\xff';
  ASSERT_EQ(ZSTD_getFrameContentSize(liar.data(), liar.size()), 0xFFFFFFFFull);

  AllocationWatch watch;
  for (const std::string* b : std::vector<const std::string*>{&bomb, &liar}) {
    for (auto [w, h] :
         {std::pair<uint32_t, uint32_t>{640, 480}, {4096, 3072}}) {
      auto d = DecodeDepth(*b, DepthCodec::kZstd, w, h);
      EXPECT_EQ(d.status().code(), StatusCode::kInvalidArgument);
      EXPECT_NE(d.status().message().find("declares"), std::string::npos)
          << d.status();
      EXPECT_EQ(DecodeColor(*b, ColorCodec::kZstd, w, h).status().code(),
                StatusCode::kInvalidArgument);
    }
    // Inside an RVL envelope and a cluster envelope.
    std::string rvl("MRVL\x01\x01\x00\x00", 8);
    for (uint32_t v : {640u, 480u}) {
      for (int i = 0; i < 4; ++i)
        rvl.push_back(static_cast<char>(v >> (8 * i)));
    }
    EXPECT_EQ(DecodeDepth(rvl + *b, DepthCodec::kRvl, 640, 480).status().code(),
              StatusCode::kInvalidArgument);
    std::string cluster("MCLU\x01\x01\x00\x00\x10\x00\x00\x00", 12);
    const float q = 0.001f;
    uint32_t qb;
    std::memcpy(&qb, &q, 4);
    for (int i = 0; i < 4; ++i)
      cluster.push_back(static_cast<char>(qb >> (8 * i)));
    EXPECT_EQ(DecodeCluster(cluster + *b, 16, q).status().code(),
              StatusCode::kInvalidArgument);
  }
  EXPECT_LE(watch.largest(), kMaxSmallAlloc);
}

TEST(WireHostile, ZstdContentSizeMustMatchDeclaredDims) {
  // A well-formed frame of a 320x240 depth image declared as 640x480.
  auto small = EncodeDepth(SyntheticDepth(320, 240, 1), DepthCodec::kZstd);
  ASSERT_TRUE(small.ok());
  EXPECT_EQ(DecodeDepth(*small, DepthCodec::kZstd, 640, 480).status().code(),
            StatusCode::kInvalidArgument);
  // One value short.
  std::string short_frame = ZstdOf(std::string(640 * 480 * 2 - 2, '\x01'));
  EXPECT_EQ(
      DecodeDepth(short_frame, DepthCodec::kZstd, 640, 480).status().code(),
      StatusCode::kInvalidArgument);
  // Unknown content size is refused (it cannot be bounded up front).
  std::string unknown = ZstdOf(std::string(kW * kH * 2, '\x01'), false);
  ASSERT_EQ(ZSTD_getFrameContentSize(unknown.data(), unknown.size()),
            ZSTD_CONTENTSIZE_UNKNOWN);
  auto s = DecodeDepth(unknown, DepthCodec::kZstd, kW, kH).status();
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("content size"), std::string::npos) << s;
  EXPECT_EQ(DecodeColor(ZstdOf(std::string(kW * kH * 3, 'a'), false),
                        ColorCodec::kZstd, kW, kH)
                .status()
                .code(),
            StatusCode::kInvalidArgument);
  // Two concatenated frames (each valid) are not one payload.
  std::string half = ZstdOf(std::string(kW * kH, '\x01'));
  EXPECT_EQ(DecodeDepth(half + half, DepthCodec::kZstd, kW, kH).status().code(),
            StatusCode::kInvalidArgument);
}

TEST(WireHostile, RvlStreamsThatOverrunAreRejected) {
  auto header = [](uint8_t flags) {
    std::string h("MRVL\x01", 5);
    h.push_back(static_cast<char>(flags));
    h.append(2, '\0');
    for (uint32_t v : {kW, kH}) {
      for (int i = 0; i < 4; ++i) h.push_back(static_cast<char>(v >> (8 * i)));
    }
    return h;
  };
  auto word = [](uint32_t w) {
    std::string s;
    for (int i = 0; i < 4; ++i) s.push_back(static_cast<char>(w >> (8 * i)));
    return s;
  };
  // zeros = 7 (nibble 0x7), nonzeros = 0x7FFFFFFF via continuation nibbles.
  EXPECT_EQ(
      DecodeDepth(header(0) + word(0x7FFFFFFF) + word(0xFFFFFFFF) + word(0x7),
                  DepthCodec::kRvl, kW, kH)
          .status()
          .code(),
      StatusCode::kInvalidArgument);
  // A VLE that never terminates.
  EXPECT_EQ(DecodeDepth(header(0) + std::string(4096, '\xff'), DepthCodec::kRvl,
                        kW, kH)
                .status()
                .code(),
            StatusCode::kInvalidArgument);
  // Zero run larger than the image: zeros = 4000 = 07640 octal, nibbles
  // least significant first with continuation bits: 0x8, 0xC, 0xE, 0x7.
  EXPECT_EQ(DecodeDepth(header(0) + word(0x8CE70000), DepthCodec::kRvl, kW, kH)
                .status()
                .code(),
            StatusCode::kInvalidArgument);
  // Delta that goes negative: zeros 0, nonzeros 1, zigzag 1 (= -1).
  EXPECT_EQ(DecodeDepth(header(0) + word(0x01100000), DepthCodec::kRvl, kW, kH)
                .status()
                .code(),
            StatusCode::kInvalidArgument);
  // Unknown flags, version and bad magic.
  auto good = EncodeDepth(SyntheticDepth(kW, kH, 2), DepthCodec::kRvl);
  std::string bad = *good;
  bad[5] = '\x02';
  EXPECT_EQ(DecodeDepth(bad, DepthCodec::kRvl, kW, kH).status().code(),
            StatusCode::kInvalidArgument);
  bad = *good;
  bad[4] = '\x02';
  EXPECT_EQ(DecodeDepth(bad, DepthCodec::kRvl, kW, kH).status().code(),
            StatusCode::kInvalidArgument);
  bad = *good;
  bad[0] = 'X';
  EXPECT_EQ(DecodeDepth(bad, DepthCodec::kRvl, kW, kH).status().code(),
            StatusCode::kInvalidArgument);
  // A zstd payload handed to the RVL decoder and vice versa.
  auto z = EncodeDepth(SyntheticDepth(kW, kH, 2), DepthCodec::kZstd);
  EXPECT_EQ(DecodeDepth(*z, DepthCodec::kRvl, kW, kH).status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(DecodeDepth(*good, DepthCodec::kZstd, kW, kH).status().code(),
            StatusCode::kInvalidArgument);
}

TEST(WireHostile, PngWithWrongFormatIsRejected) {
  // A valid PNG of the right size but the wrong pixel format is refused by
  // IHDR inspection: build one by patching the colour type byte (and CRC is
  // then wrong, which must be rejected as well).
  auto png = EncodeColor(SyntheticColor(kW, kH, 1), ColorCodec::kPng);
  ASSERT_TRUE(png.ok());
  std::string bad = *png;
  ASSERT_EQ(bad.substr(12, 4), "IHDR");
  bad[16 + 9] = 6;  // colour type RGBA
  EXPECT_EQ(DecodeColor(bad, ColorCodec::kPng, kW, kH).status().code(),
            StatusCode::kInvalidArgument);
  bad = *png;
  bad[16 + 0] = '\x7f';  // width 2^31 + ...
  EXPECT_EQ(DecodeColor(bad, ColorCodec::kPng, kW, kH).status().code(),
            StatusCode::kInvalidArgument);
}

TEST(WireHostile, RandomGarbageNeverCrashes) {
  std::mt19937 rng(20240601);
  std::uniform_int_distribution<int> byte(0, 255);
  std::uniform_int_distribution<size_t> len(0, 4096);
  const std::vector<Payload> payloads = SmallPayloads();
  AllocationWatch watch;
  for (int iter = 0; iter < 300; ++iter) {
    std::string g(len(rng), '\0');
    for (auto& ch : g) ch = static_cast<char>(byte(rng));
    for (const auto& p : payloads) {
      const Status s = p.decode(g, kW, kH);
      ASSERT_EQ(s.code(), StatusCode::kInvalidArgument)
          << p.name << " iter " << iter;
      // Same garbage behind a valid header: the body decoders get exercised.
      const Status s2 = p.decode(p.bytes.substr(0, 16) + g, kW, kH);
      ASSERT_TRUE(s2.ok() || s2.code() == StatusCode::kInvalidArgument) << s2;
    }
  }
  EXPECT_LE(watch.largest(), kMaxSmallAlloc);
}

TEST(WireHostile, BitFlipsNeverCrash) {
  std::mt19937 rng(77);
  const std::vector<Payload> payloads = SmallPayloads();
  AllocationWatch watch;
  int rejected = 0, total = 0;
  for (const auto& p : payloads) {
    std::uniform_int_distribution<size_t> pos(0, p.bytes.size() - 1);
    std::uniform_int_distribution<int> bit(0, 7), flips(1, 4);
    for (int iter = 0; iter < 400; ++iter) {
      std::string m = p.bytes;
      for (int f = flips(rng); f > 0; --f)
        m[pos(rng)] ^= static_cast<char>(1 << bit(rng));
      const Status s = p.decode(m, kW, kH);
      ASSERT_TRUE(s.ok() || s.code() == StatusCode::kInvalidArgument)
          << p.name << ": " << s;
      rejected += !s.ok();
      ++total;
    }
  }
  EXPECT_LE(watch.largest(), kMaxSmallAlloc);
  std::printf(
      "[figure] wire bit-flip fuzz: %d/%d corrupted payloads rejected, none "
      "crashed\n",
      rejected, total);
}

}  // namespace
}  // namespace mugshot::wire
