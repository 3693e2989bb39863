// Organized Kinect PCD frames -> RGB-D wire frame -> points again. PCL is
// used only to load the files; the codec under test is PCL-free.
#include <gtest/gtest.h>
#include <pcl/io/pcd_io.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "mugshot/wire/codec.h"
#include "test_data.h"
#include "tiff_frames.h"

namespace mugshot::wire {
namespace {

struct Organized {
  uint32_t width = 0, height = 0;
  std::vector<float> xyz;
  std::vector<uint8_t> rgb;
};

bool Load(const std::string& rel, Organized* out) {
  pcl::PointCloud<pcl::PointXYZRGBA> cloud;
  if (pcl::io::loadPCDFile(testing::DataPath(rel).string(), cloud) != 0)
    return false;
  if (cloud.height <= 1) return false;
  out->width = cloud.width;
  out->height = cloud.height;
  for (const auto& p : cloud.points) {
    out->xyz.insert(out->xyz.end(), {p.x, p.y, p.z});
    out->rgb.insert(out->rgb.end(), {p.r, p.g, p.b});
  }
  return true;
}

// tiff_frame: the same capture as a TIFF pair, or empty.
void CheckFrame(const std::string& rel, const std::string& tiff_frame = "") {
  SCOPED_TRACE(rel);
  Organized cloud;
  ASSERT_TRUE(Load(rel, &cloud)) << "cannot load organized PCD " << rel;
  ASSERT_EQ(cloud.width, 640u);
  ASSERT_EQ(cloud.height, 480u);

  auto frame = FrameFromOrganizedPoints(cloud.xyz.data(), cloud.rgb.data(),
                                        cloud.width, cloud.height, 0.001f);
  ASSERT_TRUE(frame.ok()) << frame.status();
  const Intrinsics& k = frame->intrinsics;
  // The data README gives fx = fy = 525 for these Kinect captures.
  EXPECT_NEAR(k.fx, 525.0f, 2.0f);
  EXPECT_NEAR(k.fy, 525.0f, 2.0f);
  EXPECT_NEAR(k.cx, 320.0f, 3.0f);
  EXPECT_NEAR(k.cy, 240.0f, 3.0f);

  // The grabber wrote each capture both as PCD and as mm-depth TIFF: the
  // depth image recovered from the points must be that TIFF exactly.
  if (!tiff_frame.empty()) {
    const DepthImage tiff_depth = LoadDepth(tiff_frame);
    const ColorImage tiff_color = LoadColor(tiff_frame);
    size_t differ = 0;
    for (size_t i = 0;
         i < tiff_depth.data.size() && i < frame->depth.data.size(); ++i) {
      differ += tiff_depth.data[i] != frame->depth.data[i];
    }
    EXPECT_EQ(tiff_depth.data.size(), frame->depth.data.size());
    EXPECT_EQ(differ, 0u) << "depth pixels differing from the TIFF";
    EXPECT_TRUE(tiff_color.rgb == frame->color.rgb)
        << "colour differs from the TIFF";
  }

  // Through the wire: lossless depth, lossless colour.
  auto depth_bytes = EncodeDepth(frame->depth, DepthCodec::kRvl);
  ASSERT_TRUE(depth_bytes.ok()) << depth_bytes.status();
  auto color_bytes = EncodeColor(frame->color, ColorCodec::kPng);
  ASSERT_TRUE(color_bytes.ok()) << color_bytes.status();
  auto depth = DecodeDepth(*depth_bytes, DepthCodec::kRvl, 640, 480);
  ASSERT_TRUE(depth.ok()) << depth.status();
  EXPECT_TRUE(depth->data == frame->depth.data);
  auto color = DecodeColor(*color_bytes, ColorCodec::kPng, 640, 480);
  ASSERT_TRUE(color.ok()) << color.status();
  EXPECT_TRUE(color->rgb == cloud.rgb);

  auto pts = PointsFromFrame(*depth, *color, k, 0.001f);
  ASSERT_TRUE(pts.ok()) << pts.status();
  ASSERT_EQ(pts->size(), size_t{640} * 480);
  size_t finite = 0, nan_mismatch = 0;
  double worst = 0, sum = 0;
  for (size_t i = 0; i < pts->size(); ++i) {
    const bool in_finite = std::isfinite(cloud.xyz[3 * i + 2]);
    const bool out_finite = std::isfinite(pts->xyz[3 * i + 2]);
    if (in_finite != out_finite) {
      ++nan_mismatch;
      continue;
    }
    if (!in_finite) continue;
    ++finite;
    double d2 = 0;
    for (int c = 0; c < 3; ++c) {
      const double d = double{pts->xyz[3 * i + c]} - cloud.xyz[3 * i + c];
      d2 += d * d;
    }
    worst = std::max(worst, std::sqrt(d2));
    sum += std::sqrt(d2);
  }
  EXPECT_EQ(nan_mismatch, 0u);
  EXPECT_GT(finite, 100000u);
  // Depth is quantised to 1 mm (error <= 0.5 mm in z, less in x and y).
  EXPECT_LT(worst, 0.001);
  EXPECT_TRUE(pts->rgb == cloud.rgb);
  std::printf(
      "[figure] wire organized %s: fx=%.3f fy=%.3f cx=%.3f cy=%.3f; %zu points "
      "re-projected, error mean %.3f mm max %.3f mm; rvl depth %zu B png "
      "colour %zu B\n",
      rel.c_str(), k.fx, k.fy, k.cx, k.cy, finite, 1000 * sum / finite,
      1000 * worst, depth_bytes->size(), color_bytes->size());
}

TEST(WirePcd, GrabberSequenceFrames) {
  MUGSHOT_REQUIRE_DATA("pcl-scenes/grabber_sequences/pcd");
  const bool have_tiff = std::filesystem::exists(testing::DataPath(kTiffDir));
  for (const char* f : kFrames) {
    CheckFrame(std::string("pcl-scenes/grabber_sequences/pcd/") + f + ".pcd",
               have_tiff ? f : "");
  }
}

TEST(WirePcd, MilkCartonScene) {
  MUGSHOT_REQUIRE_DATA("pcl-scenes/milk_cartoon_all_small_clorox.pcd");
  CheckFrame("pcl-scenes/milk_cartoon_all_small_clorox.pcd");
}

// A cluster cut out of a real frame survives the packed-cluster codec.
TEST(WirePcd, RealClusterRoundTrip) {
  MUGSHOT_REQUIRE_DATA("pcl-scenes/milk_cartoon_all_small_clorox.pcd");
  Organized cloud;
  ASSERT_TRUE(Load("pcl-scenes/milk_cartoon_all_small_clorox.pcd", &cloud));
  Points p;
  for (size_t i = 0; i < cloud.xyz.size() / 3; ++i) {
    if (!std::isfinite(cloud.xyz[3 * i + 2])) continue;
    for (int c = 0; c < 3; ++c) {
      p.xyz.push_back(cloud.xyz[3 * i + c]);
      p.rgb.push_back(cloud.rgb[3 * i + c]);
    }
  }
  for (float q : {0.001f, 0.0005f}) {
    auto enc = EncodeCluster(p, q);
    ASSERT_TRUE(enc.ok()) << enc.status();
    auto dec = DecodeCluster(*enc, static_cast<uint32_t>(p.size()), q);
    ASSERT_TRUE(dec.ok()) << dec.status();
    double worst = 0;
    for (size_t i = 0; i < p.xyz.size(); ++i) {
      worst = std::max(worst, std::abs(double{dec->xyz[i]} - p.xyz[i]));
    }
    EXPECT_LE(worst, q / 2 + 1e-6);
    EXPECT_TRUE(dec->rgb == p.rgb);
    std::printf(
        "[figure] wire cluster milk scene: %zu points at %.1f mm -> %zu B "
        "(%.2f B/point)\n",
        p.size(), q * 1000, enc->size(), double(enc->size()) / p.size());
  }
}

}  // namespace
}  // namespace mugshot::wire
