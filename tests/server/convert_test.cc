// DecodeCloud on RGB-D frames, with and without the helper thread that
// decodes the colour image and back-projects half of the rows: the same
// cloud bit for bit, the same errors, and no thread left behind on either
// way out (this test also runs under TSan, .ci/run).
#include "convert.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <random>
#include <string>
#include <vector>

#include "mugshot/wire/codec.h"

namespace mugshot::server {
namespace {

// A 64 x kH frame (37 by default, odd: the halves differ by a row) with
// holes, a depth step and a colour pattern; RVL depth, and JPEG colour or
// none.
v1::Cloud MakeFrame(v1::ColorEncoding color_encoding, uint32_t kH = 37) {
  constexpr uint32_t kW = 64;
  std::mt19937 rng(5);
  std::uniform_int_distribution<int> noise(0, 7);
  wire::DepthImage d{kW, kH, std::vector<uint16_t>(kW * kH)};
  wire::ColorImage c{kW, kH, std::vector<uint8_t>(kW * kH * 3)};
  for (uint32_t y = 0; y < kH; ++y) {
    for (uint32_t x = 0; x < kW; ++x) {
      const std::size_t i = std::size_t{y} * kW + x;
      int v =
          700 + 4 * static_cast<int>(y) + (x > kW / 2 ? 300 : 0) + noise(rng);
      if ((x * 7 + y * 3) % 19 == 0) v = 0;
      d.data[i] = static_cast<uint16_t>(v);
      c.rgb[3 * i] = static_cast<uint8_t>(x * 4 + noise(rng));
      c.rgb[3 * i + 1] = static_cast<uint8_t>(y * 6);
      c.rgb[3 * i + 2] = static_cast<uint8_t>(((x / 8 + y / 8) % 2) * 200);
    }
  }
  v1::Cloud msg;
  v1::RgbdFrame* f = msg.mutable_frame();
  f->set_width(kW);
  f->set_height(kH);
  f->set_fx(525.0f);
  f->set_fy(525.0f);
  f->set_cx(31.5f);
  f->set_cy(18.0f);
  f->set_depth_unit_m(0.001f);
  f->set_depth_encoding(v1::DEPTH_ENCODING_RVL);
  f->set_depth(wire::EncodeDepth(d, wire::DepthCodec::kRvl).value());
  f->set_color_encoding(color_encoding);
  if (color_encoding == v1::COLOR_ENCODING_JPEG) {
    f->set_color(wire::EncodeColor(c, wire::ColorCodec::kJpeg).value());
  }
  return msg;
}

void ExpectSameCloud(const DecodedCloud& a, const DecodedCloud& b) {
  ASSERT_TRUE(a.cloud && b.cloud);
  ASSERT_EQ(a.cloud->width, b.cloud->width);
  ASSERT_EQ(a.cloud->height, b.cloud->height);
  ASSERT_EQ(a.cloud->size(), b.cloud->size());
  EXPECT_EQ(a.finite_points, b.finite_points);
  EXPECT_EQ(a.has_color, b.has_color);
  // Bit for bit, NaNs included (PCL leaves the padding uninitialised).
  int differ = 0;
  for (std::size_t i = 0; i < a.cloud->size(); ++i) {
    const Point& p = (*a.cloud)[i];
    const Point& q = (*b.cloud)[i];
    if (std::memcmp(&p.x, &q.x, 3 * sizeof(float)) != 0 || p.rgba != q.rgba) {
      ++differ;
    }
  }
  EXPECT_EQ(differ, 0);
}

TEST(ConvertTest, AHelperThreadGivesTheSameFrame) {
  for (auto enc : {v1::COLOR_ENCODING_JPEG, v1::COLOR_ENCODING_NONE}) {
    // Heights 1 and 2: the upper half is empty or one row.
    for (uint32_t h : {37u, 2u, 1u}) {
      SCOPED_TRACE(testing::Message() << "height " << h << " colour " << enc);
      const v1::Cloud msg = MakeFrame(enc, h);
      auto one = DecodeCloud(msg, wire::kDefaultLimits, 1);
      ASSERT_TRUE(one.ok()) << one.status();
      auto two = DecodeCloud(msg, wire::kDefaultLimits, 2);
      ASSERT_TRUE(two.ok()) << two.status();
      ExpectSameCloud(*one, *two);
      std::size_t finite = 0;
      for (const auto& p : *one->cloud) finite += std::isfinite(p.z) ? 1 : 0;
      EXPECT_EQ(one->finite_points, finite);
      EXPECT_GT(finite, 0u);
      if (h == 37) EXPECT_LT(finite, one->cloud->size());  // the holes
    }
  }
}

TEST(ConvertTest, BadPayloadsAreInvalidArgumentWithEitherThreadCount) {
  for (std::size_t threads : {1u, 2u}) {
    v1::Cloud bad_color = MakeFrame(v1::COLOR_ENCODING_JPEG);
    bad_color.mutable_frame()->mutable_color()->resize(100);  // truncated
    auto c = DecodeCloud(bad_color, wire::kDefaultLimits, threads);
    EXPECT_EQ(c.status().code(), StatusCode::kInvalidArgument) << threads;
    EXPECT_NE(c.status().message().find("frame.color"), std::string::npos)
        << c.status();

    v1::Cloud bad_depth = MakeFrame(v1::COLOR_ENCODING_JPEG);
    bad_depth.mutable_frame()->mutable_depth()->resize(10);
    auto d = DecodeCloud(bad_depth, wire::kDefaultLimits, threads);
    EXPECT_EQ(d.status().code(), StatusCode::kInvalidArgument) << threads;
    EXPECT_NE(d.status().message().find("frame.depth"), std::string::npos)
        << d.status();

    // Both broken: the depth is reported, as before the helper existed.
    bad_depth.mutable_frame()->mutable_color()->resize(100);
    auto both = DecodeCloud(bad_depth, wire::kDefaultLimits, threads);
    EXPECT_EQ(both.status().code(), StatusCode::kInvalidArgument);
    EXPECT_NE(both.status().message().find("frame.depth"), std::string::npos)
        << both.status();
  }
}

TEST(ConvertTest, AFrameWithoutDepthIsInvalidArgument) {
  v1::Cloud msg = MakeFrame(v1::COLOR_ENCODING_JPEG);
  wire::DepthImage zero{64, 37, std::vector<uint16_t>(64 * 37, 0)};
  msg.mutable_frame()->set_depth(
      wire::EncodeDepth(zero, wire::DepthCodec::kRvl).value());
  for (std::size_t threads : {1u, 2u}) {
    auto r = DecodeCloud(msg, wire::kDefaultLimits, threads);
    EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument);
    EXPECT_NE(r.status().message().find("no valid depth"), std::string::npos)
        << r.status();
  }
}

}  // namespace
}  // namespace mugshot::server
