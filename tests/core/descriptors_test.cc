#include "mugshot/core/descriptors.h"

#include <gtest/gtest.h>
#include <pcl/features/normal_3d.h>
#include <pcl/features/vfh.h>
#include <pcl/filters/voxel_grid.h>
#include <pcl/io/pcd_io.h>
#include <pcl/search/kdtree.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <limits>
#include <numeric>
#include <optional>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "golden.h"
#include "normals.h"
#include "test_data.h"
#include "vfh.h"

namespace mugshot {
namespace {

using internal::ComputeNormals;
using internal::ComputeVfh;

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

Point MakePoint(const Eigen::Vector3d& p, std::uint8_t r = 128,
                std::uint8_t g = 128, std::uint8_t b = 128) {
  Point q;
  q.x = static_cast<float>(p.x());
  q.y = static_cast<float>(p.y());
  q.z = static_cast<float>(p.z());
  q.r = r;
  q.g = g;
  q.b = b;
  return q;
}

// A support plane in the camera frame (x right, y down, z forward), tilted
// `tilt_deg` towards the camera from a level floor, through `base`.
struct Scene {
  Eigen::Vector3d up;
  Eigen::Vector3d base;
  Eigen::Vector3d a1, a2;  // in-plane object axes after yaw
  Eigen::Vector4f Plane() const {
    return Eigen::Vector4f(static_cast<float>(up.x()),
                           static_cast<float>(up.y()),
                           static_cast<float>(up.z()),
                           static_cast<float>(-up.dot(base)));
  }
};

Scene MakeScene(double tilt_deg, double yaw_rad) {
  Scene s;
  const double t = tilt_deg * M_PI / 180.0;
  s.up = Eigen::Vector3d(0.0, -std::cos(t), -std::sin(t));
  s.base = Eigen::Vector3d(0.03, 0.20, 1.0);
  const Eigen::Vector3d x0 = Eigen::Vector3d::UnitX();
  const Eigen::Vector3d y0 = s.up.cross(x0).normalized();
  s.a1 = std::cos(yaw_rad) * x0 + std::sin(yaw_rad) * y0;
  s.a2 = s.up.cross(s.a1);
  return s;
}

// Per-axis noise: uniform in [-noise, noise], or Gaussian with sigma noise.
struct Noise {
  double size = 0.0;
  bool gaussian = false;
  Eigen::Vector3d operator()(std::mt19937& rng) const {
    if (size == 0.0) return Eigen::Vector3d::Zero();
    if (gaussian) {
      std::normal_distribution<double> n(0.0, size);
      return {n(rng), n(rng), n(rng)};
    }
    std::uniform_real_distribution<double> u(-size, size);
    return {u(rng), u(rng), u(rng)};
  }
};

// Samples the faces of a box (sides l along a1, w along a2, height h) that
// face the camera, one point per ~4 mm^2.
Cloud SampleBox(const Scene& s, double l, double w, double h, Noise noise,
                std::mt19937& rng) {
  struct Face {
    Eigen::Vector3d centre, e1, e2, normal;  // e1, e2: half-side vectors
  };
  const Eigen::Vector3d c = s.base + 0.5 * h * s.up;
  const std::vector<Face> faces = {
      {c + 0.5 * h * s.up, 0.5 * l * s.a1, 0.5 * w * s.a2, s.up},
      {c + 0.5 * l * s.a1, 0.5 * w * s.a2, 0.5 * h * s.up, s.a1},
      {c - 0.5 * l * s.a1, 0.5 * w * s.a2, 0.5 * h * s.up, -s.a1},
      {c + 0.5 * w * s.a2, 0.5 * l * s.a1, 0.5 * h * s.up, s.a2},
      {c - 0.5 * w * s.a2, 0.5 * l * s.a1, 0.5 * h * s.up, -s.a2},
  };
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Cloud cloud;
  for (const auto& f : faces) {
    if (f.normal.dot(-f.centre) <= 0.0) continue;  // faces away
    const double area = 4.0 * f.e1.norm() * f.e2.norm();
    const int count = static_cast<int>(area / 4e-6);
    for (int i = 0; i < count; ++i) {
      const Eigen::Vector3d p =
          f.centre + u(rng) * f.e1 + u(rng) * f.e2 + noise(rng);
      cloud.push_back(MakePoint(p));
    }
  }
  return cloud;
}

// A closed cylinder (radius r, height h) standing on the plane: the half of
// its side facing the camera and its top disc.
Cloud SampleCylinder(const Scene& s, double r, double h, Noise noise,
                     std::mt19937& rng) {
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  Cloud cloud;
  const int side = static_cast<int>(2.0 * M_PI * r * h / 4e-6);
  for (int i = 0; i < side; ++i) {
    const double phi = 2.0 * M_PI * u01(rng);
    const Eigen::Vector3d radial =
        std::cos(phi) * s.a1 + std::sin(phi) * s.a2;
    const Eigen::Vector3d p = s.base + r * radial + h * u01(rng) * s.up;
    if (radial.dot(-p) <= 0.0) continue;
    cloud.push_back(MakePoint(p + noise(rng)));
  }
  const int top = static_cast<int>(M_PI * r * r / 4e-6);
  for (int i = 0; i < top; ++i) {
    const double rho = r * std::sqrt(u01(rng));
    const double phi = 2.0 * M_PI * u01(rng);
    const Eigen::Vector3d p = s.base + h * s.up +
                              rho * (std::cos(phi) * s.a1 +
                                     std::sin(phi) * s.a2);
    cloud.push_back(MakePoint(p + noise(rng)));
  }
  return cloud;
}

// ---------------------------------------------------------------- geometry

// Noise of 1 mm peak to peak (uniform +-0.5 mm per axis): the envelope may
// grow by at most 0.5 mm per side, so 2 mm is a bound the estimator has to
// earn, not slack.
TEST(GeometryTest, BoxOnTiltedPlaneGivesTrueSize) {
  std::mt19937 rng(20240611);
  std::uniform_real_distribution<double> yaw(0.0, M_PI);
  for (int trial = 0; trial < 5; ++trial) {
    const Scene s = MakeScene(25.0, yaw(rng));
    const Cloud box = SampleBox(s, 0.080, 0.050, 0.120, {0.0005}, rng);
    ASSERT_GT(box.size(), 2000u);
    const Geometry g = ComputeGeometry(box, s.Plane());
    SCOPED_TRACE("trial " + std::to_string(trial));
    EXPECT_TRUE(g.plane_known);
    EXPECT_NEAR(g.height_m, 0.120, 0.002);
    EXPECT_NEAR(g.major_m, 0.080, 0.002);
    EXPECT_NEAR(g.minor_m, 0.050, 0.002);
    std::printf("[figure] box 80x50x120 mm trial %d: height %.1f major %.1f "
                "minor %.1f mm\n",
                trial, g.height_m * 1e3, g.major_m * 1e3, g.minor_m * 1e3);
  }
}

// With Gaussian noise (sigma 1 mm per axis, heavier than a Kinect's lateral
// noise at 1 m) the envelope is biased outwards by the extreme noise of a few
// thousand points, ~3 sigma per side. Documented, not hidden: the classifier's
// tolerances must cover it (models are measured the same way).
TEST(GeometryTest, GaussianNoiseBiasIsBoundedByFourSigmaPerSide) {
  std::mt19937 rng(77);
  const Scene s = MakeScene(25.0, 0.9);
  const Cloud box = SampleBox(s, 0.080, 0.050, 0.120, {0.001, true}, rng);
  const Geometry g = ComputeGeometry(box, s.Plane());
  EXPECT_GT(g.height_m, 0.120);
  EXPECT_LT(g.height_m, 0.124);
  EXPECT_GT(g.major_m, 0.080);
  EXPECT_LT(g.major_m, 0.088);
  EXPECT_GT(g.minor_m, 0.050);
  EXPECT_LT(g.minor_m, 0.058);
  std::printf("[figure] box 80x50x120 mm, gaussian sigma 1 mm: height %.1f "
              "major %.1f minor %.1f mm (envelope bias)\n",
              g.height_m * 1e3, g.major_m * 1e3, g.minor_m * 1e3);
}

TEST(GeometryTest, NoiseFreeBoxIsExact) {
  // Without noise the rectangle must be tight to well under a millimetre:
  // this separates estimator error from noise.
  std::mt19937 rng(7);
  const Scene s = MakeScene(25.0, 0.4);
  const Cloud box = SampleBox(s, 0.080, 0.050, 0.120, {}, rng);
  const Geometry g = ComputeGeometry(box, s.Plane());
  EXPECT_NEAR(g.height_m, 0.120, 3e-4);
  EXPECT_NEAR(g.major_m, 0.080, 3e-4);
  EXPECT_NEAR(g.minor_m, 0.050, 3e-4);
}

TEST(GeometryTest, CylinderGivesDiameterAndHeight) {
  std::mt19937 rng(99);
  const Scene s = MakeScene(25.0, 1.0);
  const Cloud mug = SampleCylinder(s, 0.040, 0.095, {0.0005}, rng);
  const Geometry g = ComputeGeometry(mug, s.Plane());
  EXPECT_TRUE(g.plane_known);
  EXPECT_NEAR(g.height_m, 0.095, 0.002);
  EXPECT_NEAR(g.major_m, 0.080, 0.002);
  EXPECT_NEAR(g.minor_m, 0.080, 0.002);
  std::printf("[figure] cylinder d80 h95 mm: height %.1f major %.1f minor "
              "%.1f mm\n",
              g.height_m * 1e3, g.major_m * 1e3, g.minor_m * 1e3);
}

TEST(GeometryTest, PlaneSignAndScaleDoNotMatter) {
  std::mt19937 rng(5);
  const Scene s = MakeScene(25.0, 0.3);
  const Cloud box = SampleBox(s, 0.080, 0.050, 0.120, {}, rng);
  const Geometry a = ComputeGeometry(box, s.Plane());
  const Geometry b = ComputeGeometry(box, Eigen::Vector4f(-3.0f * s.Plane()));
  EXPECT_NEAR(a.height_m, b.height_m, 1e-6);
  EXPECT_NEAR(a.major_m, b.major_m, 1e-6);
  EXPECT_NEAR(a.minor_m, b.minor_m, 1e-6);
}

TEST(GeometryTest, WithoutPlaneUsesCameraUp) {
  // Level floor (no tilt): camera -y is the true up, so the fallback must
  // still measure the box, but it must say the plane was unknown.
  std::mt19937 rng(3);
  const Scene s = MakeScene(0.0, 0.5);
  const Cloud box = SampleBox(s, 0.080, 0.050, 0.120, {}, rng);
  const Geometry g = ComputeGeometry(box, std::nullopt);
  EXPECT_FALSE(g.plane_known);
  EXPECT_NEAR(g.height_m, 0.120, 1e-3);
  EXPECT_NEAR(g.major_m, 0.080, 1e-3);
  EXPECT_NEAR(g.minor_m, 0.050, 1e-3);
}

TEST(GeometryTest, DegeneratePlaneFallsBack) {
  std::mt19937 rng(3);
  const Scene s = MakeScene(25.0, 0.5);
  const Cloud box = SampleBox(s, 0.080, 0.050, 0.120, {}, rng);
  EXPECT_FALSE(ComputeGeometry(box, Eigen::Vector4f::Zero()).plane_known);
  EXPECT_FALSE(
      ComputeGeometry(box, Eigen::Vector4f(kNaN, 1.0f, 0.0f, 1.0f))
          .plane_known);
}

TEST(GeometryTest, EmptyAndDegenerateClouds) {
  const Geometry empty = ComputeGeometry(Cloud(), std::nullopt);
  EXPECT_EQ(empty.height_m, 0.0f);
  EXPECT_EQ(empty.major_m, 0.0f);
  // Collinear points: a segment 0.1 m long lying on the plane y = 0.2.
  Cloud line;
  for (int i = 0; i <= 10; ++i) {
    line.push_back(MakePoint(Eigen::Vector3d(0.01 * i, 0.2, 1.0)));
  }
  const Geometry g =
      ComputeGeometry(line, Eigen::Vector4f(0.0f, -1.0f, 0.0f, 0.2f));
  EXPECT_NEAR(g.major_m, 0.1, 1e-6);
  EXPECT_NEAR(g.minor_m, 0.0, 1e-6);
  EXPECT_NEAR(g.height_m, 0.0, 1e-6);
}

// ------------------------------------------------------------------ colour

Cloud Uniform(int n, std::uint8_t r, std::uint8_t g, std::uint8_t b) {
  Cloud c;
  for (int i = 0; i < n; ++i) {
    c.push_back(MakePoint(Eigen::Vector3d(0.001 * i, 0.0, 1.0), r, g, b));
  }
  return c;
}

float BlockSum(const std::vector<float>& h, int block, int bins) {
  return std::accumulate(h.begin() + block * bins,
                         h.begin() + (block + 1) * bins, 0.0f);
}

TEST(ColorHistogramTest, PureRedFillsTopRedBinAndBottomGreenBlue) {
  const std::vector<float> h =
      ComputeColorHistogram(Uniform(50, 255, 0, 0), 16, ColorSpace::kRgb);
  ASSERT_EQ(h.size(), 48u);
  EXPECT_FLOAT_EQ(h[15], 1.0f);       // R = 255 -> last R bin
  EXPECT_FLOAT_EQ(h[16 + 0], 1.0f);   // G = 0 -> first G bin
  EXPECT_FLOAT_EQ(h[32 + 0], 1.0f);   // B = 0 -> first B bin
  for (int b = 0; b < 3; ++b) EXPECT_FLOAT_EQ(BlockSum(h, b, 16), 1.0f);
}

TEST(ColorHistogramTest, BlocksSumToOneForMixedColours) {
  Cloud c;
  std::mt19937 rng(11);
  std::uniform_int_distribution<int> u(0, 255);
  for (int i = 0; i < 500; ++i) {
    c.push_back(MakePoint(Eigen::Vector3d(0.0, 0.0, 1.0), u(rng), u(rng),
                          u(rng)));
  }
  c.push_back(MakePoint(Eigen::Vector3d(kNaN, 0.0, 1.0), 255, 255, 255));
  for (ColorSpace space : {ColorSpace::kRgb, ColorSpace::kChromaticity}) {
    const std::vector<float> h = ComputeColorHistogram(c, 8, space);
    ASSERT_EQ(h.size(), 24u);
    for (int b = 0; b < 3; ++b) EXPECT_NEAR(BlockSum(h, b, 8), 1.0f, 1e-6);
    for (float v : h) EXPECT_GE(v, 0.0f);
  }
}

TEST(ColorHistogramTest, RgbBinBoundaries) {
  // 16 bins over [0, 256): 15 -> bin 0, 16 -> bin 1, 128 -> bin 8.
  Cloud c = Uniform(1, 15, 16, 128);
  const std::vector<float> h = ComputeColorHistogram(c, 16, ColorSpace::kRgb);
  EXPECT_FLOAT_EQ(h[0], 1.0f);
  EXPECT_FLOAT_EQ(h[16 + 1], 1.0f);
  EXPECT_FLOAT_EQ(h[32 + 8], 1.0f);
}

TEST(ColorHistogramTest, ChromaticityInvariantToBrightness) {
  // (200, 100, 50) and its exact half (100, 50, 25): r = 200/350 = 4/7,
  // g = 2/7 in both. 16 bins: r bin floor(64/7) = 9, g bin floor(32/7) = 4.
  // Intensity (R+G+B)/3: 350/3 = 116.7 -> bin 7; 175/3 = 58.3 -> bin 3.
  const auto bright = ComputeColorHistogram(Uniform(20, 200, 100, 50), 16,
                                            ColorSpace::kChromaticity);
  const auto dark = ComputeColorHistogram(Uniform(20, 100, 50, 25), 16,
                                          ColorSpace::kChromaticity);
  ASSERT_EQ(bright.size(), 48u);
  for (int i = 0; i < 32; ++i) EXPECT_EQ(bright[i], dark[i]) << "bin " << i;
  EXPECT_FLOAT_EQ(bright[9], 1.0f);
  EXPECT_FLOAT_EQ(bright[16 + 4], 1.0f);
  EXPECT_FLOAT_EQ(bright[32 + 7], 1.0f);
  EXPECT_FLOAT_EQ(dark[32 + 3], 1.0f);
  // The RGB histogram, by contrast, moves.
  EXPECT_NE(ComputeColorHistogram(Uniform(20, 200, 100, 50), 16,
                                  ColorSpace::kRgb),
            ComputeColorHistogram(Uniform(20, 100, 50, 25), 16,
                                  ColorSpace::kRgb));
}

TEST(ColorHistogramTest, EmptyCloudIsAllZero) {
  const auto h = ComputeColorHistogram(Cloud(), 16, ColorSpace::kRgb);
  ASSERT_EQ(h.size(), 48u);
  for (float v : h) EXPECT_EQ(v, 0.0f);
}

// ------------------------------------------------------- ComputeDescriptors

Cloud TestBox(std::uint8_t r = 200, std::uint8_t g = 30, std::uint8_t b = 30) {
  std::mt19937 rng(42);
  const Scene s = MakeScene(25.0, 0.7);
  Cloud c = SampleBox(s, 0.080, 0.050, 0.120, {0.0005}, rng);
  for (auto& p : c) {
    p.r = r;
    p.g = g;
    p.b = b;
  }
  return c;
}

TEST(ComputeDescriptorsTest, RejectsEmptyAllNaNAndTooFewPoints) {
  const DescriptorOptions o;
  EXPECT_EQ(ComputeDescriptors(Cloud(), std::nullopt, o).status().code(),
            StatusCode::kInvalidArgument);

  Cloud nan_cloud;
  for (int i = 0; i < 1000; ++i) {
    Point p;
    p.x = p.y = p.z = kNaN;
    nan_cloud.push_back(p);
  }
  EXPECT_EQ(ComputeDescriptors(nan_cloud, std::nullopt, o).status().code(),
            StatusCode::kInvalidArgument);

  // kMinClusterPoints - 1 finite points, padded with NaNs that must not
  // count.
  Cloud few = TestBox();
  few.resize(kMinClusterPoints - 1);
  for (int i = 0; i < 100; ++i) few.push_back(nan_cloud[0]);
  EXPECT_EQ(ComputeDescriptors(few, std::nullopt, o).status().code(),
            StatusCode::kInvalidArgument);
}

TEST(ComputeDescriptorsTest, ACancelledCallStopsWithDeadlineExceeded) {
  const Cloud box = TestBox();
  ASSERT_GT(box.size(), 2048u) << "fewer points than the polls' stride";
  DescriptorOptions o;
  int asked = 0;
  o.cancelled = [&asked] {
    ++asked;
    return true;
  };
  const auto stopped = ComputeDescriptors(box, std::nullopt, o);
  EXPECT_EQ(stopped.status().code(), StatusCode::kDeadlineExceeded);
  EXPECT_EQ(asked, 1) << "the first poll that asks stops the call";
  // A hook that never fires changes nothing: same result as without one.
  o.cancelled = [] { return false; };
  const auto with_hook = ComputeDescriptors(box, std::nullopt, o);
  const auto without = ComputeDescriptors(box, std::nullopt, DescriptorOptions());
  ASSERT_TRUE(with_hook.ok() && without.ok()) << with_hook.status();
  EXPECT_EQ(with_hook->vfh, without->vfh);
  EXPECT_EQ(with_hook->color, without->color);
}

TEST(ComputeDescriptorsTest, RejectsDegeneratePlaneAndBadOptions) {
  const Cloud box = TestBox();
  DescriptorOptions o;
  EXPECT_EQ(
      ComputeDescriptors(box, Eigen::Vector4f::Zero(), o).status().code(),
      StatusCode::kInvalidArgument);
  o.normal_radius_m = 0.0f;
  EXPECT_EQ(ComputeDescriptors(box, std::nullopt, o).status().code(),
            StatusCode::kInvalidArgument);
  o = DescriptorOptions();
  o.color_bins = 0;
  EXPECT_EQ(ComputeDescriptors(box, std::nullopt, o).status().code(),
            StatusCode::kInvalidArgument);
  for (float leaf : {-0.001f, kNaN}) {
    o = DescriptorOptions();
    o.normal_support_leaf_m = leaf;
    const auto bad = ComputeDescriptors(box, std::nullopt, o);
    EXPECT_EQ(bad.status().code(), StatusCode::kInvalidArgument);
    EXPECT_NE(bad.status().message().find("normal_support_leaf_m"),
              std::string::npos)
        << bad.status();
  }
  // A leaf of its own (not voxel_leaf_m's) and none at all both work.
  for (float leaf : {0.0f, 0.003f}) {
    o = DescriptorOptions();
    o.normal_support_leaf_m = leaf;
    EXPECT_TRUE(ComputeDescriptors(box, std::nullopt, o).ok()) << leaf;
  }
}

TEST(ComputeDescriptorsTest, FullDescriptorOfABox) {
  std::mt19937 rng(42);
  const Scene s = MakeScene(25.0, 0.7);
  Cloud box = SampleBox(s, 0.080, 0.050, 0.120, {0.0005}, rng);
  for (auto& p : box) {
    p.r = 255;
    p.g = 0;
    p.b = 0;
  }
  const std::size_t finite = box.size();
  Point nan_point;
  nan_point.x = nan_point.y = nan_point.z = kNaN;
  box.push_back(nan_point);

  const DescriptorOptions o;
  auto d = ComputeDescriptors(box, s.Plane(), o);
  ASSERT_TRUE(d.ok()) << d.status();
  EXPECT_EQ(d->num_points, static_cast<int>(finite));

  ASSERT_EQ(d->vfh.size(), static_cast<std::size_t>(kVfhBins));
  double sum = 0.0;
  for (float v : d->vfh) {
    EXPECT_GT(v, 0.0f);
    sum += v;
  }
  EXPECT_NEAR(sum, 1.0, 1e-5);

  // The centroid of a box resting at base (0.03, 0.2, 1.0): within a box
  // half-diagonal of the base point.
  EXPECT_NEAR(d->range_m, s.base.norm(), 0.08);

  EXPECT_TRUE(d->geometry.plane_known);
  EXPECT_NEAR(d->geometry.height_m, 0.120, 0.002);
  EXPECT_NEAR(d->geometry.major_m, 0.080, 0.002);
  EXPECT_NEAR(d->geometry.minor_m, 0.050, 0.002);

  ASSERT_EQ(d->color.size(), 3u * o.color_bins);
  EXPECT_FLOAT_EQ(d->color[o.color_bins - 1], 1.0f);
}

TEST(ComputeDescriptorsTest, BlackCloudHasNoColour) {
  const auto d = ComputeDescriptors(TestBox(0, 0, 0), std::nullopt,
                                    DescriptorOptions());
  ASSERT_TRUE(d.ok()) << d.status();
  EXPECT_TRUE(d->color.empty());
  EXPECT_FALSE(d->geometry.plane_known);
}

TEST(ComputeDescriptorsTest, RangeIsCentroidDistance) {
  // A 10 x 10 grid of points 1 cm apart, centred on (0, 0, 2).
  Cloud c;
  for (int i = 0; i < 10; ++i) {
    for (int j = 0; j < 10; ++j) {
      c.push_back(MakePoint(
          Eigen::Vector3d(0.01 * (i - 4.5), 0.01 * (j - 4.5), 2.0)));
    }
  }
  DescriptorOptions o;
  o.voxel_leaf_m = 0.0f;
  o.normal_radius_m = 0.025f;
  const auto d = ComputeDescriptors(c, std::nullopt, o);
  ASSERT_TRUE(d.ok()) << d.status();
  EXPECT_NEAR(d->range_m, 2.0f, 1e-5);
  EXPECT_EQ(d->num_points, 100);
}

TEST(FingerprintTest, CanonicalAndSensitiveToEveryField) {
  const DescriptorOptions a;
  EXPECT_EQ(a.Fingerprint(), DescriptorOptions().Fingerprint());
  const std::string f = a.Fingerprint();
  // Sorted keys, shortest float spelling.
  EXPECT_NE(f.find("\"voxel_leaf_m\":0.005"), std::string::npos) << f;
  EXPECT_LT(f.find("\"color_bins\""), f.find("\"voxel_leaf_m\"")) << f;
  std::vector<DescriptorOptions> changed(9, a);
  changed[0].voxel_leaf_m = 0.004f;
  changed[1].normal_radius_m = 0.02f;
  changed[2].vfh_normalize_bins = !a.vfh_normalize_bins;
  changed[3].vfh_normalize_distances = !a.vfh_normalize_distances;
  changed[4].vfh_size_component = !a.vfh_size_component;
  changed[5].vfh_epsilon = 1e-5f;
  changed[6].color_bins = 8;
  changed[7].color_space = a.color_space == ColorSpace::kRgb
                               ? ColorSpace::kChromaticity
                               : ColorSpace::kRgb;
  changed[8].normal_support_leaf_m = 0.0f;
  for (std::size_t i = 0; i < changed.size(); ++i) {
    EXPECT_NE(changed[i].Fingerprint(), f) << "field " << i;
  }
}

// The descriptors of a seeded synthetic cluster (a cylinder whose colour
// changes with height, on a tilted plane) against the golden file of the
// current descriptor_version: stored views are compared with new queries
// only while their versions are equal, so output that changes under the same
// version is a silent break of every database. When this fails on purpose,
// bump kDescriptorVersion (core/src/descriptors.cc), run the test once with
// MUGSHOT_WRITE_GOLDEN=1 and commit the new file in place of the old one.
TEST(FingerprintTest, DescriptorsOfASeededClusterMatchTheirVersionsGolden) {
  std::mt19937 rng(20261222);
  const Scene s = MakeScene(20.0, 0.3);
  Cloud cloud = SampleCylinder(s, 0.04, 0.10, Noise{0.0005, true}, rng);
  for (Point& p : cloud) {
    const double h = (Eigen::Vector3d(p.x, p.y, p.z) - s.base).dot(s.up);
    const double t = std::clamp(h / 0.10, 0.0, 1.0);
    p.r = static_cast<std::uint8_t>(200 - 120 * t);
    p.g = static_cast<std::uint8_t>(60 + 100 * t);
    p.b = static_cast<std::uint8_t>(40 + 30 * t);
  }
  auto d = ComputeDescriptors(cloud, s.Plane(), DescriptorOptions());
  ASSERT_TRUE(d.ok()) << d.status().ToString();
  std::vector<double> values(d->vfh.begin(), d->vfh.end());
  values.push_back(d->geometry.height_m);
  values.push_back(d->geometry.major_m);
  values.push_back(d->geometry.minor_m);
  values.insert(values.end(), d->color.begin(), d->color.end());
  values.push_back(d->range_m);
  values.push_back(d->num_points);

  const std::string fingerprint = DescriptorOptions().Fingerprint();
  const std::string key = "\"descriptor_version\":";
  const std::size_t at = fingerprint.find(key);
  ASSERT_NE(at, std::string::npos) << fingerprint;
  const int version = std::atoi(fingerprint.c_str() + at + key.size());
  const std::string relative =
      "core/golden/descriptors_v" + std::to_string(version) + ".txt";
  const std::filesystem::path golden = testing::GoldenPath(relative);
  std::ostringstream fresh;
  fresh.precision(9);
  for (double v : values) fresh << v << "\n";
  const std::optional<std::string> text =
      testing::ReadGolden(relative, fresh.str());
  ASSERT_TRUE(text) << "no golden descriptors for descriptor_version "
                    << version << " (" << golden
                    << "): bump the version only together with the golden "
                    << "file (see this test's comment)";
  std::istringstream in(*text);
  std::vector<double> expected;
  for (double v; in >> v;) expected.push_back(v);
  ASSERT_EQ(expected.size(), values.size()) << golden;
  // Tolerances far above float rounding across optimisation levels and far
  // below any change of method: a VFH bin holds ~1/308 of the mass.
  int changed = 0;
  for (std::size_t i = 0; i < values.size(); ++i) {
    const double tol = i < d->vfh.size() ? 2e-5 : 1e-5;
    if (std::fabs(values[i] - expected[i]) > tol) ++changed;
  }
  EXPECT_EQ(changed, 0)
      << changed << " of " << values.size()
      << " descriptor values differ from " << golden
      << " while descriptor_version is still " << version
      << ": stored views would be compared with incomparable queries; bump "
      << "kDescriptorVersion and write a new golden (see this test's comment)";
}

// --------------------------------------------------------------------- VFH

// Cluster and normals of one tutorial file.
struct RefCluster {
  Cloud cloud;
  pcl::PointCloud<pcl::Normal> normals;
  std::vector<float> reference;  // PCL's VFH from the tutorial
};

bool LoadRefCluster(const std::filesystem::path& path, RefCluster* out) {
  pcl::PointCloud<pcl::PointXYZRGBNormal> in;
  if (pcl::io::loadPCDFile(path.string(), in) != 0) return false;
  std::string ref_path = path.string();
  ref_path.insert(ref_path.size() - 4, "_vfh");
  pcl::PointCloud<pcl::VFHSignature308> ref;
  if (pcl::io::loadPCDFile(ref_path, ref) != 0 || ref.size() != 1) {
    return false;
  }
  for (const auto& p : in) {
    Point q;
    q.x = p.x;
    q.y = p.y;
    q.z = p.z;
    out->cloud.push_back(q);
    pcl::Normal n;
    n.normal_x = p.normal_x;
    n.normal_y = p.normal_y;
    n.normal_z = p.normal_z;
    out->normals.push_back(n);
  }
  out->reference.assign(ref[0].histogram, ref[0].histogram + kVfhBins);
  return true;
}

std::vector<std::filesystem::path> RefClusterPaths() {
  std::vector<std::filesystem::path> paths;
  for (const auto& dir : std::filesystem::directory_iterator(
           testing::DataPath("vfh-kitchen"))) {
    if (!dir.is_directory()) continue;
    for (const auto& f : std::filesystem::directory_iterator(dir.path())) {
      const std::string name = f.path().filename().string();
      if (name.size() > 9 && name.substr(name.size() - 9) == "_nxyz.pcd") {
        paths.push_back(f.path());
      }
    }
  }
  std::sort(paths.begin(), paths.end());
  return paths;
}

// L1 over the f1, f2, f3 and viewpoint blocks (mass ~400), scaled to
// unit-mass histograms, and the largest single-bin difference there.
struct VfhDiff {
  double l1 = 0.0, max_bin = 0.0, distance_l1 = 0.0;
};
VfhDiff Compare(const std::vector<float>& a, const std::vector<float>& b) {
  VfhDiff d;
  for (int i = 0; i < kVfhBins; ++i) {
    const double diff = std::abs(double{a[i]} - b[i]);
    if (i >= 135 && i < 180) {
      d.distance_l1 += diff / 100.0;
      continue;
    }
    d.max_bin = std::max(d.max_bin, diff);
    d.l1 += diff / 400.0;
  }
  return d;
}

// Golden test against the VFH that PCL computed for its tutorial (2009-10).
// Blocks: f1 [0,45) f2 [45,90) f3 [90,135) distance [135,180) viewpoint
// [180,308), each summing to ~100. f1, f2, f3 and the viewpoint block must
// agree bin for bin, up to the input files' precision: the PCDs store
// coordinates and normals in ASCII with 5 significant digits, while the
// reference was computed from the full-precision cloud, so a few points in
// a thousand sit on the other side of a bin edge (one point moves 100/(n-1)
// = 0.015..0.05 of a bin's 100-scale mass). The test measures that floor
// itself by re-rounding our own input at the same precision.
// Tolerance: max bin difference < 0.25, unit-mass L1 < 5e-3; the PCL 1.13
// estimator misses by 5-90 per bin and L1 ~ 0.3. The distance block is
// reported only: the tutorial normalised distances by |centroid - bounding-
// box max corner|, not roll-invariant; we use the farthest point.
TEST(VfhTest, MatchesPclTutorialReference) {
  MUGSHOT_REQUIRE_DATA("vfh-kitchen");
  const auto paths = RefClusterPaths();
  ASSERT_EQ(paths.size(), 70u);
  const DescriptorOptions o;
  std::mt19937 rng(1234);
  int agree = 0;
  double worst_bin = 0.0, worst_l1 = 0.0, sum_l1 = 0.0, sum_floor = 0.0;
  double sum_distance = 0.0;
  for (const auto& path : paths) {
    RefCluster c;
    ASSERT_TRUE(LoadRefCluster(path, &c)) << path;
    auto vfh = ComputeVfh(c.cloud, c.normals, o, /*renormalize=*/false);
    ASSERT_TRUE(vfh.ok()) << path << ": " << vfh.status();
    ASSERT_EQ(vfh->size(), static_cast<std::size_t>(kVfhBins));
    const VfhDiff d = Compare(*vfh, c.reference);
    EXPECT_LT(d.max_bin, 0.25) << path;
    EXPECT_LT(d.l1, 5e-3) << path;
    if (d.max_bin < 0.25 && d.l1 < 5e-3) ++agree;
    worst_bin = std::max(worst_bin, d.max_bin);
    worst_l1 = std::max(worst_l1, d.l1);
    sum_l1 += d.l1;
    sum_distance += d.distance_l1;

    // Precision floor: jitter every input value by up to one unit of the
    // 5th significant digit, as the ASCII export did.
    std::uniform_real_distribution<double> u(-0.5, 0.5);
    auto jitter = [&](float& v) {
      if (v == 0.0f) return;
      const double unit = std::pow(10.0, std::floor(std::log10(std::abs(v))) - 4);
      v = static_cast<float>(v + u(rng) * unit);
    };
    for (auto& p : c.cloud) {
      jitter(p.x);
      jitter(p.y);
      jitter(p.z);
    }
    for (auto& n : c.normals) {
      jitter(n.normal_x);
      jitter(n.normal_y);
      jitter(n.normal_z);
    }
    auto jittered = ComputeVfh(c.cloud, c.normals, o, false);
    ASSERT_TRUE(jittered.ok());
    sum_floor += Compare(*jittered, *vfh).l1;
  }
  const double n = static_cast<double>(paths.size());
  std::printf(
      "[figure] vfh agreement: %d/%zu clusters within tolerance over %zu "
      "clusters (f1,f2,f3,viewpoint: mean L1 %.2e, worst L1 %.2e, worst bin "
      "%.3f of 100; input-precision floor mean L1 %.2e); distance block "
      "(different normaliser by design) mean L1 %.3f\n",
      agree, paths.size(), paths.size(), sum_l1 / n, worst_l1, worst_bin,
      sum_floor / n, sum_distance / n);
}

// Documents why we do not use pcl::VFHEstimation: in PCL 1.13 its f2 block
// (a cosine) is binned as if it were an angle in [-pi, pi], so bins outside
// 15..29 stay empty, while the tutorial reference fills them. If this test
// fails after a PCL upgrade, PCL has changed its estimator: re-run the golden
// comparison with it before switching back.
TEST(VfhTest, Pcl113EstimatorStillDeviates) {
  MUGSHOT_REQUIRE_DATA("vfh-kitchen");
  RefCluster c;
  ASSERT_TRUE(LoadRefCluster(RefClusterPaths().front(), &c));
  pcl::VFHEstimation<Point, pcl::Normal, pcl::VFHSignature308> vfh;
  vfh.setInputCloud(std::make_shared<Cloud>(c.cloud));
  vfh.setInputNormals(
      std::make_shared<pcl::PointCloud<pcl::Normal>>(c.normals));
  pcl::PointCloud<pcl::VFHSignature308> out;
  vfh.compute(out);
  ASSERT_EQ(out.size(), 1u);
  double pcl_outside = 0.0, ref_outside = 0.0;
  for (int i = 45; i < 90; ++i) {
    if (i - 45 >= 15 && i - 45 <= 29) continue;
    pcl_outside += out[0].histogram[i];
    ref_outside += c.reference[i];
  }
  EXPECT_EQ(pcl_outside, 0.0);
  EXPECT_GT(ref_outside, 10.0);
}

TEST(VfhTest, RenormalisedHistogramIsPositiveAndSumsToOne) {
  MUGSHOT_REQUIRE_DATA("vfh-kitchen");
  RefCluster c;
  ASSERT_TRUE(LoadRefCluster(RefClusterPaths().front(), &c));
  const auto v = ComputeVfh(c.cloud, c.normals, DescriptorOptions(), true);
  ASSERT_TRUE(v.ok()) << v.status();
  ASSERT_EQ(v->size(), static_cast<std::size_t>(kVfhBins));
  double sum = 0.0;
  for (float x : *v) {
    EXPECT_GT(x, 0.0f);
    sum += x;
  }
  EXPECT_NEAR(sum, 1.0, 1e-5);
}

TEST(VfhTest, IndependentOfRangeAlongTheViewRay) {
  // Sliding the object along the ray through its centroid changes no angle
  // the VFH measures; PCL 1.13's viewpoint block would shrink with range.
  std::mt19937 rng(8);
  const Scene s = MakeScene(25.0, 0.3);
  Cloud near_box = SampleBox(s, 0.080, 0.050, 0.120, {}, rng);
  pcl::PointCloud<pcl::Normal> normals;
  // Exact face normals, oriented to the camera, from the sampler's geometry:
  // recompute them with PCL on the near copy and reuse for the far one.
  auto near_ptr = std::make_shared<Cloud>(near_box);
  pcl::NormalEstimation<Point, pcl::Normal> ne;
  ne.setInputCloud(near_ptr);
  ne.setRadiusSearch(0.01);
  ne.compute(normals);
  Eigen::Vector3f centroid = Eigen::Vector3f::Zero();
  for (const auto& p : near_box) centroid += p.getVector3fMap();
  centroid /= static_cast<float>(near_box.size());
  Cloud far_box = near_box;
  const Eigen::Vector3f shift = centroid.normalized() * 0.8f;
  for (auto& p : far_box) p.getVector3fMap() += shift;
  DescriptorOptions o;
  const auto a = ComputeVfh(near_box, normals, o, false);
  const auto b = ComputeVfh(far_box, normals, o, false);
  ASSERT_TRUE(a.ok() && b.ok());
  double l1 = 0.0;
  for (int i = 0; i < kVfhBins; ++i) l1 += std::abs((*a)[i] - (*b)[i]);
  // Float rounding of the shifted coordinates may move a few points.
  EXPECT_LT(l1 / 500.0, 2e-3);
}

// ------------------------------------------------------------------ normals

// pcl::NormalEstimation + KdTree, as ComputeDescriptors did before its
// kd-tree-free normals: the reference for ComputeNormals.
pcl::PointCloud<pcl::Normal> PclNormals(const Cloud& queries,
                                        const Cloud& surface, float radius) {
  pcl::NormalEstimation<Point, pcl::Normal> ne;
  ne.setInputCloud(std::make_shared<Cloud>(queries));
  ne.setSearchSurface(std::make_shared<Cloud>(surface));
  ne.setSearchMethod(std::make_shared<pcl::search::KdTree<Point>>());
  ne.setRadiusSearch(radius);
  ne.setViewPoint(0.0f, 0.0f, 0.0f);
  pcl::PointCloud<pcl::Normal> out;
  ne.compute(out);
  return out;
}

struct NormalAgreement {
  int both_nan = 0, nan_mismatch = 0, compared = 0;
  double max_angle = 0.0, max_curvature = 0.0;
  int over_1e3 = 0;  // normals more than 1e-3 rad apart
};

bool NormalIsFinite(const pcl::Normal& n) {
  return std::isfinite(n.normal_x) && std::isfinite(n.normal_y) &&
         std::isfinite(n.normal_z);
}

NormalAgreement CompareNormals(const pcl::PointCloud<pcl::Normal>& a,
                               const pcl::PointCloud<pcl::Normal>& b) {
  NormalAgreement r;
  for (std::size_t i = 0; i < a.size() && i < b.size(); ++i) {
    const bool fa = NormalIsFinite(a[i]), fb = NormalIsFinite(b[i]);
    if (!fa || !fb) {
      (fa == fb ? r.both_nan : r.nan_mismatch) += 1;
      continue;
    }
    ++r.compared;
    // Signed: the orientation towards the sensor must agree too.
    const double dot = a[i].getNormalVector3fMap().cast<double>().dot(
        b[i].getNormalVector3fMap().cast<double>());
    const double angle = std::acos(std::clamp(dot, -1.0, 1.0));
    r.max_angle = std::max(r.max_angle, angle);
    if (angle > 1e-3) ++r.over_1e3;
    r.max_curvature = std::max(
        r.max_curvature, std::abs(double{a[i].curvature} - b[i].curvature));
  }
  return r;
}

// On the real kitchen clusters, at the radius and sampling ComputeDescriptors
// uses (5 mm voxel centroids as queries, full resolution as the surface).
// Tolerance: the neighbour sets are identical and only the covariance's
// summation differs, so the normals agree to float rounding except where the
// two smallest eigenvalues nearly tie (then any rounding turns the normal):
// <= 0.2 % of the normals may differ by more than 1e-3 rad.
TEST(NormalsTest, MatchPclNormalEstimationOnKitchenClusters) {
  MUGSHOT_REQUIRE_DATA("vfh-kitchen");
  const auto paths = RefClusterPaths();
  ASSERT_EQ(paths.size(), 70u);
  NormalAgreement total;
  for (std::size_t i = 0; i < paths.size(); i += 7) {
    RefCluster c;
    ASSERT_TRUE(LoadRefCluster(paths[i], &c)) << paths[i];
    Cloud queries;
    pcl::VoxelGrid<Point> grid;
    grid.setInputCloud(std::make_shared<Cloud>(c.cloud));
    grid.setLeafSize(0.005f, 0.005f, 0.005f);
    grid.filter(queries);
    ASSERT_GT(queries.size(), 50u);
    auto ours = ComputeNormals(queries, c.cloud, 0.015f);
    ASSERT_TRUE(ours.ok()) << ours.status();
    ASSERT_EQ(ours->size(), queries.size());
    const NormalAgreement r =
        CompareNormals(*ours, PclNormals(queries, c.cloud, 0.015f));
    EXPECT_EQ(r.nan_mismatch, 0) << paths[i];
    EXPECT_LE(r.over_1e3, std::max(1, r.compared / 500)) << paths[i];
    total.compared += r.compared;
    total.both_nan += r.both_nan;
    total.nan_mismatch += r.nan_mismatch;
    total.over_1e3 += r.over_1e3;
    total.max_angle = std::max(total.max_angle, r.max_angle);
    total.max_curvature = std::max(total.max_curvature, r.max_curvature);
  }
  EXPECT_GT(total.compared, 1000);
  EXPECT_LT(total.max_curvature, 1e-3);
  std::printf(
      "[figure] normals vs pcl::NormalEstimation (10 kitchen clusters, r 1.5 "
      "cm): %d compared, %d > 1e-3 rad, max angle %.2e rad, max |dcurv| "
      "%.1e, NaN mismatches %d\n",
      total.compared, total.over_1e3, total.max_angle, total.max_curvature,
      total.nan_mismatch);
}

// ComputeDescriptors' VFH with its default normals (the 5 mm voxel centroids
// as queries and as the neighbourhood, on the coarser grid a thinned
// surface gets) against the same VFH from pcl::VoxelGrid + a
// pcl::NormalEstimation on those centroids, on real kitchen clusters.
// Tolerance: PCL sums each voxel's points in another order and so does the
// covariance, so a few normals in a thousand land in another bin (as in
// MatchesPclTutorialReference: max bin < 0.25 of the 100-scale, L1 < 5e-3,
// here on the renormalised histogram; on these ten clusters they came out
// identical, 2026-12-18). With the full-resolution
// neighbourhood instead (normal_support_leaf_m = 0) the same comparison
// misses by far more, which shows the test sees the neighbourhood used.
TEST(ComputeDescriptorsTest, NormalsFromTheVoxelCentroidsMatchPcl) {
  MUGSHOT_REQUIRE_DATA("vfh-kitchen");
  const auto paths = RefClusterPaths();
  ASSERT_EQ(paths.size(), 70u);
  const DescriptorOptions o;
  ASSERT_EQ(o.normal_support_leaf_m, o.voxel_leaf_m);
  DescriptorOptions full = o;
  full.normal_support_leaf_m = 0.0f;
  EXPECT_NE(o.Fingerprint(), full.Fingerprint());
  double worst_l1 = 0.0, worst_bin = 0.0, min_full_l1 = 1e9;
  for (std::size_t i = 0; i < paths.size(); i += 7) {
    RefCluster c;
    ASSERT_TRUE(LoadRefCluster(paths[i], &c)) << paths[i];
    auto ours = ComputeDescriptors(c.cloud, std::nullopt, o);
    ASSERT_TRUE(ours.ok()) << paths[i] << ": " << ours.status();
    auto sampled = std::make_shared<Cloud>();
    pcl::VoxelGrid<Point> grid;
    grid.setInputCloud(std::make_shared<Cloud>(c.cloud));
    grid.setLeafSize(o.voxel_leaf_m, o.voxel_leaf_m, o.voxel_leaf_m);
    grid.filter(*sampled);
    ASSERT_GE(sampled->size(), 50u);
    const auto normals = PclNormals(*sampled, *sampled, o.normal_radius_m);
    auto ref = ComputeVfh(*sampled, normals, o, /*renormalize=*/true);
    ASSERT_TRUE(ref.ok()) << ref.status();
    // Compare works on blocks of ~100; renormalised histograms sum to 1
    // over five blocks.
    const auto blocks = [](std::vector<float> v) {
      for (float& x : v) x *= 500.0f;
      return v;
    };
    const VfhDiff d = Compare(blocks(ours->vfh), blocks(*ref));
    worst_l1 = std::max(worst_l1, d.l1);
    worst_bin = std::max(worst_bin, d.max_bin);
    auto with_full = ComputeDescriptors(c.cloud, std::nullopt, full);
    ASSERT_TRUE(with_full.ok()) << with_full.status();
    min_full_l1 =
        std::min(min_full_l1, Compare(blocks(with_full->vfh), blocks(*ref)).l1);
  }
  std::printf(
      "[figure] VFH, normals from the 5 mm centroids vs PCL's on the same "
      "centroids (10 kitchen clusters): worst L1 %.2e, worst bin %.3f; "
      "full-resolution neighbourhood vs the same reference: best L1 %.2e\n",
      worst_l1, worst_bin, min_full_l1);
  EXPECT_LT(worst_l1, 5e-3);
  EXPECT_LT(worst_bin, 0.25);
  EXPECT_GT(min_full_l1, 5e-3);  // the tolerance can tell them apart
}

// A tilted, noisy plane with a hole, NaN points (in the surface and among
// the queries) and isolated points with no neighbour within the radius.
TEST(NormalsTest, MatchPclWithHoleNaNsAndIsolatedPoints) {
  std::mt19937 rng(77);
  std::normal_distribution<double> noise(0.0, 0.0005);
  const Eigen::Vector3d normal =
      Eigen::Vector3d(0.2, -0.6, -1.0).normalized();  // towards the sensor
  const Eigen::Vector3d e1 = normal.unitOrthogonal(), e2 = normal.cross(e1);
  const Eigen::Vector3d origin(0.05, 0.1, 0.9);
  Cloud surface;
  for (double u = -0.05; u <= 0.05; u += 0.002) {
    for (double v = -0.05; v <= 0.05; v += 0.002) {
      if (u * u + v * v < 0.015 * 0.015) continue;  // the hole
      surface.push_back(
          MakePoint(origin + u * e1 + v * e2 + noise(rng) * normal));
    }
  }
  Point nan_point;
  nan_point.x = nan_point.y = nan_point.z = kNaN;
  for (std::size_t i = 0; i < surface.size(); i += 50) {
    surface.insert(surface.begin() + i, nan_point);
  }
  surface.push_back(MakePoint(origin + Eigen::Vector3d(0.3, 0.0, 0.0)));
  surface.push_back(MakePoint(origin + Eigen::Vector3d(0.0, 0.3, 0.0)));
  surface.is_dense = false;
  const Cloud& queries = surface;  // every point, NaNs included

  auto ours = ComputeNormals(queries, surface, 0.01f);
  ASSERT_TRUE(ours.ok()) << ours.status();
  ASSERT_EQ(ours->size(), queries.size());
  const NormalAgreement r =
      CompareNormals(*ours, PclNormals(queries, surface, 0.01f));
  EXPECT_EQ(r.nan_mismatch, 0);
  // The NaN queries and the two isolated points.
  const int nan_queries = static_cast<int>((surface.size() - 2 + 49) / 51);
  EXPECT_GE(r.both_nan, nan_queries + 2);
  EXPECT_LE(r.both_nan, nan_queries + 3);
  EXPECT_GT(r.compared, 2000);
  EXPECT_LE(r.over_1e3, r.compared / 500);
  EXPECT_LT(r.max_curvature, 1e-3);
  // And both are right: the normals face the sensor, along the plane's.
  int off = 0;
  for (const auto& n : *ours) {
    if (!NormalIsFinite(n)) continue;
    if (n.getNormalVector3fMap().cast<double>().dot(normal) < 0.98) ++off;
  }
  EXPECT_LE(off, r.compared / 100);
  std::printf(
      "[figure] normals vs pcl::NormalEstimation (plane with hole and NaNs): "
      "%d compared, %d both NaN, max angle %.2e rad\n",
      r.compared, r.both_nan, r.max_angle);
}

TEST(NormalsTest, RejectsBadRadiusAndHandlesEmptySurface) {
  const Cloud box = TestBox();
  EXPECT_EQ(ComputeNormals(box, box, 0.0f).status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(ComputeNormals(box, box, kNaN).status().code(),
            StatusCode::kInvalidArgument);
  auto none = ComputeNormals(box, Cloud(), 0.01f);
  ASSERT_TRUE(none.ok()) << none.status();
  ASSERT_EQ(none->size(), box.size());
  EXPECT_FALSE(NormalIsFinite((*none)[0]));
}

// Below kMinClusterPoints the descriptor is refused before any normal is
// computed, however dense the points are.
TEST(ComputeDescriptorsTest, DenseClusterBelowMinimumIsRejected) {
  Cloud tiny;
  for (int i = 0; i < kMinClusterPoints - 1; ++i) {
    tiny.push_back(
        MakePoint(Eigen::Vector3d(0.001 * (i % 6), 0.001 * (i / 6), 0.8)));
  }
  const auto d = ComputeDescriptors(tiny, std::nullopt, DescriptorOptions());
  EXPECT_EQ(d.status().code(), StatusCode::kInvalidArgument);
  tiny.push_back(MakePoint(Eigen::Vector3d(0.0, 0.0051, 0.8)));
  EXPECT_TRUE(ComputeDescriptors(tiny, std::nullopt, DescriptorOptions()).ok());
}

TEST(VfhTest, RejectsMismatchedNormals) {
  Cloud c = Uniform(10, 0, 0, 0);
  pcl::PointCloud<pcl::Normal> n;
  n.resize(9);
  EXPECT_EQ(ComputeVfh(c, n, DescriptorOptions(), true).status().code(),
            StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace mugshot
