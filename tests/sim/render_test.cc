#include <gtest/gtest.h>

#include <cmath>
#include <ctime>
#include <cstring>
#include <memory>
#include <vector>

#include "mugshot/sim/objects.h"
#include "mugshot/sim/render.h"
#include "mugshot/sim/scene.h"

namespace mugshot::sim {
namespace {

constexpr float kPi = 3.14159265358979f;

// World = camera frame (identity camera pose): x right, y down, z forward.
Scene OneMesh(Mesh mesh, const Eigen::Affine3f& pose, int32_t id = kFirstObject) {
  Scene s;
  s.instances.push_back({std::make_shared<const Mesh>(std::move(mesh)), pose, id});
  return s;
}

// A big plane facing the camera (normal along -z) at depth z, tilted by
// `tilt_deg` about the image's vertical axis.
Scene Plane(float z, float tilt_deg = 0.0f) {
  Mesh plane = MakeQuadGrid(4.0f, 4.0f, 0.25f, {0.6f, 0.6f, 0.6f});
  return OneMesh(std::move(plane),
                 Eigen::Translation3f(0, 0, z) *
                     Eigen::AngleAxisf(tilt_deg * kPi / 180, Eigen::Vector3f::UnitY()),
                 kBackground);
}

struct Stats {
  int n = 0;
  double mean = 0, sigma = 0;
};

// Depth statistics over the central (2r+1)^2 window.
Stats CentreDepth(const Cloud& c, int r) {
  Stats s;
  double sum = 0, sum2 = 0;
  for (int v = 240 - r; v <= 240 + r; ++v) {
    for (int u = 320 - r; u <= 320 + r; ++u) {
      const auto& p = c.at(u, v);
      if (!std::isfinite(p.z)) continue;
      ++s.n;
      sum += p.z;
      sum2 += double(p.z) * p.z;
    }
  }
  if (s.n > 0) {
    s.mean = sum / s.n;
    s.sigma = std::sqrt(std::max(0.0, sum2 / s.n - s.mean * s.mean));
  }
  return s;
}

TEST(RenderTest, IdealBoxHasExactDepthAndExtent) {
  // 20 cm cube, centre 1 m ahead: the front face is at z = 0.9 and spans
  // u in [319.5 - 58.33, 319.5 + 58.33], i.e. pixels 262..377 (116 pixels).
  const Scene scene = OneMesh(MakeBox({0.2f, 0.2f, 0.2f}, {0.8f, 0.2f, 0.2f}, 0.05f),
                              Eigen::Affine3f(Eigen::Translation3f(0, 0, 1.0f)));
  auto frame = RenderScene(scene, SensorModel::Ideal(), 1);
  ASSERT_TRUE(frame.ok()) << frame.status();
  const Cloud& c = *frame->cloud;
  ASSERT_EQ(c.width, 640u);
  ASSERT_EQ(c.height, 480u);
  EXPECT_FALSE(c.is_dense);
  EXPECT_NEAR(c.at(320, 240).z, 0.9f, 1e-5f);
  int row = 0, col = 0, finite = 0;
  for (int u = 0; u < 640; ++u) row += std::isfinite(c.at(u, 240).z);
  for (int v = 0; v < 480; ++v) col += std::isfinite(c.at(320, v).z);
  EXPECT_EQ(row, 116);
  EXPECT_EQ(col, 116);
  for (size_t i = 0; i < c.size(); ++i) {
    const auto& p = c[i];
    const bool f = std::isfinite(p.z);
    EXPECT_EQ(frame->instance_ids[i], f ? kFirstObject : kNoReturn);
    if (!f) continue;
    ++finite;
    ASSERT_NEAR(p.z, 0.9f, 1e-4f);
    ASSERT_LE(std::abs(p.x), 0.1f + 1e-4f);
    ASSERT_LE(std::abs(p.y), 0.1f + 1e-4f);
  }
  EXPECT_EQ(finite, 116 * 116);
  // Ideal lighting: albedo * (ambient + diffuse * n.l) with no noise, so
  // every pixel of the flat face has the same colour, red-dominant.
  EXPECT_GT(c.at(320, 240).r, 3 * c.at(320, 240).g);
  EXPECT_EQ(c.at(300, 250).rgba, c.at(340, 230).rgba);
}

TEST(RenderTest, NoisyBoxStaysOnItsFaceWithinNoise) {
  const Scene scene = OneMesh(MakeBox({0.2f, 0.2f, 0.2f}, {0.8f, 0.2f, 0.2f}, 0.05f),
                              Eigen::Affine3f(Eigen::Translation3f(0, 0, 1.0f)));
  const SensorModel sensor;  // defaults
  auto frame = RenderScene(scene, sensor, 42);
  ASSERT_TRUE(frame.ok());
  const Cloud& c = *frame->cloud;
  // sigma(0.9) = 1.2 + 1.9 * 0.25 = 1.675 mm; the depth step at 0.9 m is
  // 0.81 * 0.125 / (525 * 0.075) = 2.57 mm.
  const float tol = 4 * sensor.AxialSigma(0.9f) + sensor.DepthStep(0.9f);
  EXPECT_NEAR(c.at(320, 240).z, 0.9f, tol);
  int row = 0, on_face = 0, finite = 0;
  for (int u = 0; u < 640; ++u) row += std::isfinite(c.at(u, 240).z);
  for (const auto& p : c) {
    if (!std::isfinite(p.z)) continue;
    ++finite;
    on_face += std::abs(p.z - 0.9f) < tol && std::abs(p.x) < 0.1f + 0.003f &&
               std::abs(p.y) < 0.1f + 0.003f;
  }
  // The edge band removes about a pixel on each side, jitter moves the rest.
  EXPECT_GE(row, 108);
  EXPECT_LE(row, 118);
  EXPECT_GT(finite, 100 * 100);
  EXPECT_GE(on_face, finite * 0.995);
  std::printf("[figure] noisy box: row extent %d px (ideal 116), %d points, %.2f%% on face\n",
              row, finite, 100.0 * on_face / finite);
}

TEST(RenderTest, AxialNoiseGrowsWithRangeAsModelled) {
  SensorModel sensor;
  sensor.disparity_step_px = 0.0f;  // isolate the Gaussian term
  sensor.dropout_probability = 0.0f;
  double measured[2];
  const float ranges[2] = {0.8f, 1.4f};
  for (int k = 0; k < 2; ++k) {
    auto frame = RenderScene(Plane(ranges[k]), sensor, 5 + k);
    ASSERT_TRUE(frame.ok());
    const Stats s = CentreDepth(*frame->cloud, 100);
    ASSERT_EQ(s.n, 201 * 201);
    EXPECT_NEAR(s.mean, ranges[k], 0.0005);
    const double model = sensor.AxialSigma(ranges[k]);  // 1.504 / 3.1 mm
    measured[k] = s.sigma;
    EXPECT_NEAR(s.sigma / model, 1.0, 0.05) << "z = " << ranges[k];
    std::printf("[figure] axial sigma at %.1f m: %.3f mm (model %.3f mm)\n", ranges[k],
                1000 * s.sigma, 1000 * model);
  }
  EXPECT_GT(measured[1], 1.8 * measured[0]);
}

TEST(RenderTest, DisparityQuantisationPutsDepthsOnTheLattice) {
  SensorModel sensor;
  sensor.axial_noise_base_m = 0.0f;
  sensor.axial_noise_quadratic_m = 0.0f;
  // Without noise a tilted plane at 1.4 m shows terraces: every depth is
  // f * b / (k / 8) for an integer k.
  auto frame = RenderScene(Plane(1.4f, 30.0f), sensor, 3);
  ASSERT_TRUE(frame.ok());
  const double fb = 525.0 * 0.075;
  int n = 0, on_lattice = 0;
  for (const auto& p : *frame->cloud) {
    if (!std::isfinite(p.z)) continue;
    ++n;
    const double k = fb / p.z / 0.125;
    on_lattice += std::abs(k - std::round(k)) < 1e-3;
  }
  ASSERT_GT(n, 100000);
  EXPECT_EQ(on_lattice, n);

  // With noise and quantisation the spread is about sqrt(sigma^2 + step^2/12).
  SensorModel both;
  both.dropout_probability = 0.0f;
  auto noisy = RenderScene(Plane(1.4f), both, 9);
  ASSERT_TRUE(noisy.ok());
  const Stats s = CentreDepth(*noisy->cloud, 100);
  const double step = both.DepthStep(1.4f);  // 6.2 mm
  const double expect = std::sqrt(std::pow(both.AxialSigma(1.4f), 2) + step * step / 12);
  EXPECT_NEAR(s.sigma / expect, 1.0, 0.12);
  std::printf("[figure] depth sigma at 1.4 m with quantisation: %.3f mm (expected %.3f, step %.2f mm)\n",
              1000 * s.sigma, 1000 * expect, 1000 * step);
}

TEST(RenderTest, GrazingSurfacesReturnNothing) {
  const SensorModel sensor;  // max incidence 78 degrees
  auto steep = RenderScene(Plane(1.0f, 60.0f), sensor, 1);
  auto grazing = RenderScene(Plane(1.0f, 85.0f), sensor, 1);
  SensorModel no_limit = sensor;
  no_limit.max_incidence_deg = 90.0f;
  // At 85 degrees neighbouring pixels differ by several cm off-centre, which
  // the depth-edge band (rightly) treats as a discontinuity.
  no_limit.depth_edge_band_px = 0;
  auto grazing_seen = RenderScene(Plane(1.0f, 85.0f), no_limit, 1);
  ASSERT_TRUE(steep.ok() && grazing.ok() && grazing_seen.ok());
  // Central 41x41 window: rays within 2.3 degrees of the axis.
  const int total = 41 * 41;
  const int n_steep = CentreDepth(*steep->cloud, 20).n;
  const int n_grazing = CentreDepth(*grazing->cloud, 20).n;
  const int n_seen = CentreDepth(*grazing_seen->cloud, 20).n;
  EXPECT_GT(n_steep, 0.97 * total);
  EXPECT_EQ(n_grazing, 0);
  EXPECT_GT(n_seen, 0.97 * total);
  std::printf("[figure] returns in centre window: 60 deg %d/%d, 85 deg %d/%d (%d without limit)\n",
              n_steep, total, n_grazing, total, n_seen);
}

TEST(RenderTest, DepthEdgesLoseABandAndDropoutRemovesPixels) {
  const Scene box = OneMesh(MakeBox({0.2f, 0.2f, 0.2f}, {0.5f, 0.5f, 0.5f}, 0.05f),
                            Eigen::Affine3f(Eigen::Translation3f(0, 0, 1.0f)));
  SensorModel sensor = SensorModel::Ideal();
  sensor.depth_edge_band_px = 2;
  auto banded = RenderScene(box, sensor, 1);
  ASSERT_TRUE(banded.ok());
  int row = 0;
  for (int u = 0; u < 640; ++u) row += std::isfinite(banded->cloud->at(u, 240).z);
  EXPECT_EQ(row, 116 - 2 * 2);

  sensor = SensorModel::Ideal();
  sensor.dropout_probability = 0.2f;
  auto dropped = RenderScene(box, sensor, 1);
  ASSERT_TRUE(dropped.ok());
  int n = 0;
  for (const auto& p : *dropped->cloud) n += std::isfinite(p.z);
  EXPECT_NEAR(n / double(116 * 116), 0.8, 0.02);
}

// Bitwise equality of every field the PCD holds (memcmp of whole points
// would also compare PCL's padding).
bool SameBits(const Cloud& a, const Cloud& b) {
  if (a.size() != b.size()) return false;
  for (size_t i = 0; i < a.size(); ++i) {
    if (std::memcmp(&a[i].x, &b[i].x, 3 * sizeof(float)) != 0 || a[i].rgba != b[i].rgba) {
      return false;
    }
  }
  return true;
}

TEST(RenderTest, SameSeedSameBytesDifferentSeedDifferent) {
  auto mug = std::make_shared<const Mesh>(*ObjectByName("mug_medium"));
  auto gs = GenerateScene({{"mug_medium", mug}}, SceneOptions(), SensorModel(), 11);
  ASSERT_TRUE(gs.ok()) << gs.status();
  auto a = RenderScene(gs->scene, SensorModel(), 123);
  auto b = RenderScene(gs->scene, SensorModel(), 123);
  auto c = RenderScene(gs->scene, SensorModel(), 124);
  ASSERT_TRUE(a.ok() && b.ok() && c.ok());
  EXPECT_TRUE(SameBits(*a->cloud, *b->cloud));
  EXPECT_EQ(a->instance_ids, b->instance_ids);
  EXPECT_FALSE(SameBits(*a->cloud, *c->cloud));

  // A scene from another seed differs too; the same seed regenerates it.
  auto gs2 = GenerateScene({{"mug_medium", mug}}, SceneOptions(), SensorModel(), 12);
  auto gs1 = GenerateScene({{"mug_medium", mug}}, SceneOptions(), SensorModel(), 11);
  ASSERT_TRUE(gs2.ok() && gs1.ok());
  auto d = RenderScene(gs2->scene, SensorModel(), 123);
  auto e = RenderScene(gs1->scene, SensorModel(), 123);
  ASSERT_TRUE(d.ok() && e.ok());
  EXPECT_FALSE(SameBits(*a->cloud, *d->cloud));
  EXPECT_TRUE(SameBits(*a->cloud, *e->cloud));

  // Some finite points but not all: a real scene.
  int finite = 0;
  for (const auto& p : *a->cloud) finite += std::isfinite(p.z);
  EXPECT_GT(finite, 100000);
  EXPECT_LT(finite, 640 * 480);

  // CPU time, not wall time: the build machine is shared.
  double ms = 1e9;
  for (int i = 0; i < 8; ++i) {
    const std::clock_t t0 = std::clock();
    (void)RenderScene(gs->scene, SensorModel(), i);
    ms = std::min(ms, 1000.0 * (std::clock() - t0) / CLOCKS_PER_SEC);
  }
  std::printf("[figure] render CPU time, VGA table scene with one mug: %.1f ms/frame, best of 8 (info only)\n", ms);
}

TEST(RenderTest, BadInputsAreErrors) {
  Scene s = Plane(1.0f);
  SensorModel bad;
  bad.intrinsics.width = 0;
  EXPECT_EQ(RenderScene(s, bad, 1).status().code(), StatusCode::kInvalidArgument);
  bad = SensorModel();
  bad.intrinsics.fx = -1;
  EXPECT_EQ(RenderScene(s, bad, 1).status().code(), StatusCode::kInvalidArgument);
  Scene null_mesh;
  null_mesh.instances.push_back({nullptr, Eigen::Affine3f::Identity(), 0});
  EXPECT_EQ(RenderScene(null_mesh, SensorModel(), 1).status().code(),
            StatusCode::kInvalidArgument);
  Mesh broken = MakeQuadGrid(1, 1, 1, {1, 1, 1});
  broken.faces[0][0] = 99;
  EXPECT_EQ(RenderScene(OneMesh(broken, Eigen::Affine3f::Identity()), SensorModel(), 1)
                .status().code(),
            StatusCode::kInvalidArgument);
  s.world_from_camera.translation().x() = std::nanf("");
  EXPECT_EQ(RenderScene(s, SensorModel(), 1).status().code(), StatusCode::kInvalidArgument);

  // Empty scene: all NaN, all kNoReturn. Geometry behind the camera: same.
  auto empty = RenderScene(Scene(), SensorModel(), 1);
  ASSERT_TRUE(empty.ok());
  for (size_t i = 0; i < empty->cloud->size(); ++i) {
    ASSERT_FALSE(std::isfinite((*empty->cloud)[i].x));
    ASSERT_EQ(empty->instance_ids[i], kNoReturn);
  }
  auto behind = RenderScene(Plane(-1.0f), SensorModel(), 1);
  ASSERT_TRUE(behind.ok());
  int n = 0;
  for (const auto& p : *behind->cloud) n += std::isfinite(p.z);
  EXPECT_EQ(n, 0);
}

TEST(RenderTest, NearClippedFloorRendersWithoutGaps) {
  // A floor 1 m below the camera, extending behind it: the triangles that
  // cross the camera plane must be clipped, not dropped or smeared.
  Scene s;
  s.instances.push_back({std::make_shared<const Mesh>(MakeQuadGrid(20, 20, 5, {0.5f, 0.5f, 0.5f})),
                         Eigen::Affine3f(Eigen::Translation3f(0, 1.0f, 0) *
                                         Eigen::AngleAxisf(kPi / 2, Eigen::Vector3f::UnitX())),
                         kBackground});
  auto f = RenderScene(s, SensorModel::Ideal(), 1);
  ASSERT_TRUE(f.ok());
  // Every pixel below the horizon (v > cy) sees the floor at y = 1:
  // z = fy * 1 / (v - cy) as long as z < 10 m (half the floor).
  for (int v = 300; v < 480; v += 7) {
    for (int u = 0; u < 640; u += 13) {
      const auto& p = f->cloud->at(u, v);
      ASSERT_TRUE(std::isfinite(p.z)) << u << "," << v;
      ASSERT_NEAR(p.y, 1.0f, 1e-3f);
      ASSERT_NEAR(p.z, 525.0f / (v - 239.5f), 1e-3f);
    }
  }
  for (int u = 0; u < 640; u += 13) {
    ASSERT_FALSE(std::isfinite(f->cloud->at(u, 100).z));
  }
}

}  // namespace
TEST(SensorPresetTest, NamesResolveAndDiffer) {
  for (const std::string& name : SensorModel::PresetNames()) {
    EXPECT_TRUE(SensorModel::Preset(name).ok()) << name;
  }
  const SensorModel kinect = *SensorModel::Preset("kinect");
  const SensorModel noisy = *SensorModel::Preset("noisy");
  const SensorModel qvga = *SensorModel::Preset("qvga");
  const SensorModel d435 = *SensorModel::Preset("d435");
  EXPECT_EQ(kinect.intrinsics.width, SensorModel().intrinsics.width);
  EXPECT_NEAR(noisy.AxialSigma(1.0f), 2.5f * kinect.AxialSigma(1.0f), 1e-6f);
  EXPECT_EQ(qvga.intrinsics.width, 320);
  EXPECT_EQ(qvga.intrinsics.height, 240);
  EXPECT_FLOAT_EQ(qvga.intrinsics.fx, kinect.intrinsics.fx / 2.0f);
  EXPECT_EQ(d435.intrinsics.width, 848);
  EXPECT_LT(d435.intrinsics.fx, kinect.intrinsics.fx);  // wider view
  EXPECT_EQ(SensorModel::Preset("ideal")->AxialSigma(1.0f), 0.0f);
  const StatusOr<SensorModel> bad = SensorModel::Preset("kinect2");
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(bad.status().message().find("d435"), std::string::npos);
}

// A QVGA sensor renders a quarter of the VGA points of the same object.
TEST(SensorPresetTest, QvgaSeesAQuarterOfThePoints) {
  const Scene scene =
      OneMesh(MakeBox({0.2f, 0.2f, 0.2f}, {0.8f, 0.2f, 0.2f}, 0.05f),
              Eigen::Affine3f(Eigen::Translation3f(0, 0, 1.0f)));
  SensorModel qvga = SensorModel::Ideal();
  qvga.intrinsics = SensorModel::Preset("qvga")->intrinsics;
  auto a = RenderScene(scene, SensorModel::Ideal(), 1);
  auto b = RenderScene(scene, qvga, 1);
  ASSERT_TRUE(a.ok() && b.ok());
  auto finite = [](const Frame& f) {
    int n = 0;
    for (const auto& p : f.cloud->points) n += std::isfinite(p.z) ? 1 : 0;
    return n;
  };
  ASSERT_EQ(b->cloud->width, 320u);
  ASSERT_GT(finite(*b), 1000);
  EXPECT_NEAR(static_cast<double>(finite(*a)) / finite(*b), 4.0, 0.2);
}

}  // namespace mugshot::sim
