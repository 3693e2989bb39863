// internal::WithoutFlyingPixels against a brute-force density count, and on
// what it exists for: the trail of mixed depths a Kinect returns behind an
// object's silhouette.
#include "flying_pixels.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "mask_points.h"
#include "mugshot/core/segmentation.h"

namespace mugshot {
namespace {

using testing::AddCap;
constexpr auto P = testing::GreyPoint;

TEST(FlyingPixelsTest, DropsTheTrailBehindTheSilhouette) {
  Cloud c;
  AddCap(&c, 0.0f, 0.0f, 0.7f);
  const std::size_t cap = c.size();
  // Every 2nd silhouette pixel has a mixed depth 1-14 cm behind the edge,
  // as ball_1_1_126 of the wrgbd data (65 of 1257 points).
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> behind(0.01f, 0.14f);
  for (float a = 0.0f; a < 6.28f; a += 0.085f) {
    const float z = 0.7f + behind(rng);
    c.push_back(P(0.0305f * std::cos(a) * z / 0.7f,
                  0.0305f * std::sin(a) * z / 0.7f, z));
  }
  ASSERT_GT(c.size() - cap, 60u);
  const float leaf = 0.0075f;
  const std::vector<int> kept = internal::WithoutFlyingPixels(c, leaf);
  std::vector<char> is_kept(c.size(), 0);
  for (int i : kept) is_kept[i] = 1;
  // The cap stays but for a few lone points of its grazing rim, whose
  // 3-D neighbourhood the steep surface leaves nearly empty.
  std::size_t cap_dropped = 0;
  for (std::size_t i = 0; i < cap; ++i) {
    const float rho = std::hypot(c[i].x, c[i].y);
    if (rho < 0.028f) EXPECT_TRUE(is_kept[i]) << c[i].x << " " << c[i].y;
    cap_dropped += !is_kept[i];
  }
  EXPECT_LE(cap_dropped, cap / 200);
  // Within two cells of the cap a trail point shares the surface's block.
  for (std::size_t i = cap; i < c.size(); ++i) {
    if (c[i].z > 0.7f + 2.0f * leaf) EXPECT_FALSE(is_kept[i]) << c[i].z;
  }
  // Through DropBackground the object is the cap and what hugs it.
  Cloud::Ptr object = DropBackground(c, SegmentationOptions());
  for (const Point& p : *object) EXPECT_LT(p.z, 0.7f + 2.0f * leaf);
}

// Brute force: each point's block count over all points, times its squared
// range, against a tenth of the median.
std::vector<int> BruteForce(const Cloud& c, float leaf) {
  std::vector<int> finite;
  for (std::size_t i = 0; i < c.size(); ++i) {
    if (std::isfinite(c[i].x) && std::isfinite(c[i].y) && std::isfinite(c[i].z)) {
      finite.push_back(int(i));
    }
  }
  auto cell = [&](const Point& p, int a) {
    return long(std::floor((a == 0 ? p.x : a == 1 ? p.y : p.z) / leaf));
  };
  std::vector<double> density;
  for (int i : finite) {
    int n = 0;
    for (int j : finite) {
      bool near = true;
      for (int a = 0; a < 3; ++a) near &= std::labs(cell(c[i], a) - cell(c[j], a)) <= 1;
      n += near;
    }
    const Point& p = c[i];
    density.push_back(n * (double(p.x) * p.x + double(p.y) * p.y + double(p.z) * p.z));
  }
  std::vector<double> sorted = density;
  std::sort(sorted.begin(), sorted.end());
  const double floor = internal::kFlyingPixelDensityShare * sorted[sorted.size() / 2];
  std::vector<int> out;
  for (std::size_t k = 0; k < finite.size(); ++k) {
    if (density[k] >= floor) out.push_back(finite[k]);
  }
  return out;
}

TEST(FlyingPixelsTest, AgreesWithBruteForceOnRandomClouds) {
  std::mt19937 rng(20261221);
  for (int trial = 0; trial < 30; ++trial) {
    Cloud c;
    // A dense blob and sparse strays at several ranges, some NaN.
    std::normal_distribution<float> blob(0.0f, 0.01f + 0.001f * trial);
    std::uniform_real_distribution<float> stray(-0.1f, 0.1f);
    const float z0 = 0.5f + 0.05f * trial;
    for (int i = 0; i < 400; ++i) c.push_back(P(blob(rng), blob(rng), z0 + blob(rng)));
    for (int i = 0; i < 40; ++i) c.push_back(P(stray(rng), stray(rng), z0 + stray(rng)));
    if (trial % 3 == 0) {
      c[5].x = std::numeric_limits<float>::quiet_NaN();
      c[7].z = std::numeric_limits<float>::infinity();
    }
    const float leaf = 0.004f + 0.0005f * trial;
    EXPECT_EQ(internal::WithoutFlyingPixels(c, leaf), BruteForce(c, leaf)) << trial;
  }
}

TEST(FlyingPixelsTest, DegenerateInputs) {
  Cloud empty;
  EXPECT_TRUE(internal::WithoutFlyingPixels(empty, 0.0075f).empty());
  // A million coincident points share one cell: all kept, in linear time.
  Cloud same;
  same.resize(1000000, P(0.1f, 0.2f, 0.9f));
  EXPECT_EQ(internal::WithoutFlyingPixels(same, 0.0075f).size(), 1000000u);
  // Points on a line are equally dense: all kept.
  Cloud line;
  for (int i = 0; i < 5000; ++i) line.push_back(P(0.0f, 0.0f, 0.5f + 1e-4f * i));
  EXPECT_EQ(internal::WithoutFlyingPixels(line, 0.0075f).size(), 5000u);
  // Too few points for a median, or a bad leaf: every finite point stays.
  Cloud few;
  for (int i = 0; i < internal::kFlyingPixelMinPoints - 1; ++i) {
    few.push_back(P(0.0f, 0.0f, 0.5f + 0.05f * i));
  }
  few.push_back(P(std::numeric_limits<float>::quiet_NaN(), 0.0f, 1.0f));
  EXPECT_EQ(internal::WithoutFlyingPixels(few, 0.0075f).size(), few.size() - 1);
  EXPECT_EQ(internal::WithoutFlyingPixels(line, 0.0f).size(), 5000u);
  EXPECT_EQ(internal::WithoutFlyingPixels(
                line, std::numeric_limits<float>::quiet_NaN()).size(),
            5000u);
}

}  // namespace
}  // namespace mugshot
