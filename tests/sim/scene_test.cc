#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "mugshot/sim/objects.h"
#include "mugshot/sim/render.h"
#include "mugshot/sim/scene.h"

namespace mugshot::sim {
namespace {

std::map<std::string, Mesh> Paper() {
  std::map<std::string, Mesh> m;
  for (auto& o : PaperObjects()) m[o.name] = o.mesh;
  return m;
}

Eigen::Vector3f MeanFaceColor(const Mesh& m) {
  Eigen::Vector3f s = Eigen::Vector3f::Zero();
  for (size_t f = 0; f < m.faces.size(); ++f) s += m.FaceColor(f);
  return s / static_cast<float>(m.faces.size());
}

float Height(const Mesh& m) { return m.MaxCorner().z() - m.MinCorner().z(); }

TEST(ObjectsTest, PaperObjectsHaveTheDocumentedShapes) {
  const auto objs = PaperObjects();
  ASSERT_EQ(objs.size(), 7u);
  const char* names[] = {"mug_tiny", "mug_medium", "mug_big", "robot_mug_white",
                         "robot_mug_red", "cow_mug", "teddy_bear"};
  for (size_t i = 0; i < 7; ++i) {
    EXPECT_EQ(objs[i].name, names[i]);
    EXPECT_TRUE(objs[i].mesh.Validate().ok()) << names[i];
    EXPECT_NEAR(objs[i].mesh.MinCorner().z(), 0.0f, 1e-6f) << names[i];
  }
  auto p = Paper();
  EXPECT_NEAR(Height(p["mug_tiny"]), 0.065f, 0.001f);
  EXPECT_NEAR(Height(p["mug_medium"]), 0.095f, 0.001f);
  EXPECT_NEAR(Height(p["mug_big"]), 0.120f, 0.001f);
  // Uniform scaling: same topology and colour, vertices proportional.
  const Mesh& tiny = p["mug_tiny"];
  const Mesh& big = p["mug_big"];
  ASSERT_EQ(tiny.vertices.size(), big.vertices.size());
  ASSERT_EQ(tiny.faces, big.faces);
  for (size_t i = 0; i < tiny.vertices.size(); i += 17) {
    ASSERT_LT((tiny.vertices[i] * (120.0f / 65.0f) - big.vertices[i]).norm(), 1e-5f);
  }
  EXPECT_LT((MeanFaceColor(tiny) - MeanFaceColor(big)).norm(), 1e-6f);

  // Robot mugs: identical geometry, different colour.
  const Mesh& rw = p["robot_mug_white"];
  const Mesh& rr = p["robot_mug_red"];
  ASSERT_EQ(rw.vertices, rr.vertices);
  ASSERT_EQ(rw.faces, rr.faces);
  const Eigen::Vector3f cw = MeanFaceColor(rw), cr = MeanFaceColor(rr);
  EXPECT_GT(cr.x() - cr.y(), 0.4f);
  EXPECT_LT(std::abs(cw.x() - cw.y()), 0.05f);
  EXPECT_GT(cw.y(), 0.6f);
  // ... and a different shape from the plain mug.
  EXPECT_GT(std::abs(FootprintRadius(rw) - FootprintRadius(p["mug_medium"])), 0.002f);
  EXPECT_NEAR(Height(rw), 0.102f, 0.001f);

  // Cow mug: close to the big mug, white with a fair share of black.
  const Mesh& cow = p["cow_mug"];
  EXPECT_NEAR(Height(cow), Height(big), 0.005f);
  EXPECT_NEAR(FootprintRadius(cow) / FootprintRadius(big), 1.0f, 0.15f);
  int black = 0;
  for (size_t f = 0; f < cow.faces.size(); ++f) black += cow.FaceColor(f).maxCoeff() < 0.2f;
  const double black_share = double(black) / cow.faces.size();
  EXPECT_GT(black_share, 0.03);
  EXPECT_LT(black_share, 0.4);

  // Teddy: brown, 15-25 cm.
  const Mesh& bear = p["teddy_bear"];
  EXPECT_GT(Height(bear), 0.15f);
  EXPECT_LT(Height(bear), 0.25f);
  const Eigen::Vector3f cb = MeanFaceColor(bear);
  EXPECT_GT(cb.x(), cb.y());
  EXPECT_GT(cb.y(), cb.z());
  std::printf("[figure] paper objects (height mm, footprint radius mm, faces):");
  for (const auto& o : objs) {
    std::printf(" %s %.0f/%.0f/%zu", o.name.c_str(), 1000 * Height(o.mesh),
                1000 * FootprintRadius(o.mesh), o.mesh.faces.size());
  }
  std::printf("\n");

  const auto distractors = DistractorObjects();
  ASSERT_EQ(distractors.size(), 3u);
  for (const auto& d : distractors) {
    EXPECT_TRUE(d.mesh.Validate().ok()) << d.name;
    EXPECT_GT(Height(d.mesh), 0.04f) << d.name;
  }
  EXPECT_EQ(ObjectByName("no_such").status().code(), StatusCode::kNotFound);
}

struct Measured {
  int pixels = 0;
  float height_p995 = 0;  // metres above the table plane
  Eigen::Vector3f mean_rgb = Eigen::Vector3f::Zero();
};

Measured MeasureObject(const GeneratedScene& gs, const Frame& f) {
  const Eigen::Vector4f plane = gs.TablePlaneInCamera();
  std::vector<float> h;
  Measured m;
  for (size_t i = 0; i < f.instance_ids.size(); ++i) {
    if (f.instance_ids[i] != kFirstObject) continue;
    const auto& p = (*f.cloud)[i];
    h.push_back(plane.head<3>().dot(p.getVector3fMap()) + plane.w());
    m.mean_rgb += Eigen::Vector3f(p.r, p.g, p.b);
  }
  m.pixels = static_cast<int>(h.size());
  if (h.empty()) return m;
  m.mean_rgb /= static_cast<float>(h.size());
  std::sort(h.begin(), h.end());
  m.height_p995 = h[static_cast<size_t>(0.995 * (h.size() - 1))];
  return m;
}

TEST(SceneTest, EveryPaperObjectRendersAtItsSize) {
  std::map<std::string, Measured> got;
  for (const auto& o : PaperObjects()) {
    auto mesh = std::make_shared<const Mesh>(o.mesh);
    // Same seed for all: the table, camera and light draws are identical.
    auto gs = GenerateScene({{o.name, mesh}}, SceneOptions(), SensorModel(), 2024);
    ASSERT_TRUE(gs.ok()) << gs.status();
    auto f = RenderScene(gs->scene, SensorModel(), 77);
    ASSERT_TRUE(f.ok());
    const Measured m = MeasureObject(*gs, *f);
    const float h = gs->objects[0].height_m;
    EXPECT_GT(m.pixels, 300) << o.name;
    EXPECT_GT(m.height_p995, 0.8f * h) << o.name;
    EXPECT_LT(m.height_p995, h + 0.012f) << o.name;
    std::printf("[figure] %s: %d px, height above plane %.1f mm (mesh %.1f mm), "
                "camera %.2f m at %.0f deg\n",
                o.name.c_str(), m.pixels, 1000 * m.height_p995, 1000 * h,
                gs->camera_distance_m, gs->camera_elevation_deg);
    got[o.name] = m;
  }
  EXPECT_LT(got["mug_tiny"].height_p995, got["mug_medium"].height_p995);
  EXPECT_LT(got["mug_medium"].height_p995, got["mug_big"].height_p995);
  EXPECT_LT(got["mug_tiny"].pixels, got["mug_medium"].pixels);
  EXPECT_LT(got["mug_medium"].pixels, got["mug_big"].pixels);
  // Robot mugs: same geometry, so the same pixels; the colour tells them apart.
  EXPECT_EQ(got["robot_mug_white"].pixels, got["robot_mug_red"].pixels);
  const Eigen::Vector3f w = got["robot_mug_white"].mean_rgb, r = got["robot_mug_red"].mean_rgb;
  // White balance varies per view (+-6 % per channel), so compare ratios.
  EXPECT_GT(r.x() / r.y(), 2.0f);
  EXPECT_GT(w.x() / w.y(), 0.75f);
  EXPECT_LT(w.x() / w.y(), 1.33f);
  EXPECT_GT(w.y() - r.y(), 50.0f);
}

TEST(SceneTest, RobotMugsRenderIdenticalGeometry) {
  auto p = Paper();
  auto white = std::make_shared<const Mesh>(p["robot_mug_white"]);
  auto red = std::make_shared<const Mesh>(p["robot_mug_red"]);
  auto gw = GenerateScene({{"w", white}}, SceneOptions(), SensorModel(), 5);
  auto gr = GenerateScene({{"r", red}}, SceneOptions(), SensorModel(), 5);
  ASSERT_TRUE(gw.ok() && gr.ok());
  auto fw = RenderScene(gw->scene, SensorModel(), 9);
  auto fr = RenderScene(gr->scene, SensorModel(), 9);
  ASSERT_TRUE(fw.ok() && fr.ok());
  EXPECT_EQ(fw->instance_ids, fr->instance_ids);
  for (size_t i = 0; i < fw->cloud->size(); ++i) {
    const auto& a = (*fw->cloud)[i];
    const auto& b = (*fr->cloud)[i];
    ASSERT_EQ(std::memcmp(&a.x, &b.x, 3 * sizeof(float)), 0) << i;
  }
}

TEST(SceneTest, ObjectsStandUprightWithoutOverlapOnTheTable) {
  std::vector<ObjectRequest> req;
  for (const char* n : {"mug_big", "cow_mug", "teddy_bear", "robot_mug_red"}) {
    req.push_back({n, std::make_shared<const Mesh>(*ObjectByName(n))});
  }
  const SceneOptions opt;
  for (uint64_t seed = 1; seed <= 20; ++seed) {
    auto gs = GenerateScene(req, opt, SensorModel(), seed);
    ASSERT_TRUE(gs.ok()) << gs.status();
    ASSERT_EQ(gs->objects.size(), 4u);
    const Eigen::Vector3f t = gs->table_size_m;
    EXPECT_GE(t.x(), opt.table_length_min_m);
    EXPECT_LE(t.x(), opt.table_length_max_m);
    EXPECT_GE(t.z(), opt.table_height_min_m);
    EXPECT_LE(t.z(), opt.table_height_max_m);
    for (size_t i = 0; i < 4; ++i) {
      const auto& a = gs->objects[i];
      EXPECT_EQ(a.instance_id, kFirstObject + static_cast<int>(i));
      EXPECT_LE(std::abs(a.position_m.x()) + a.footprint_radius_m, t.x() / 2);
      EXPECT_LE(std::abs(a.position_m.y()) + a.footprint_radius_m, t.y() / 2);
      EXPECT_TRUE(a.table_from_object.linear().col(2).isApprox(Eigen::Vector3f::UnitZ(), 1e-5f));
      for (size_t j = 0; j < i; ++j) {
        const auto& b = gs->objects[j];
        EXPECT_GE((a.position_m - b.position_m).norm(),
                  a.footprint_radius_m + b.footprint_radius_m + opt.object_gap_m - 1e-6f);
      }
    }
    // Camera within the documented ranges, above the table, plane oriented.
    EXPECT_GE(gs->camera_distance_m, opt.camera_distance_min_m);
    EXPECT_LE(gs->camera_distance_m, opt.camera_distance_max_m);
    EXPECT_GE(gs->camera_elevation_deg, opt.camera_elevation_min_deg);
    EXPECT_LE(gs->camera_elevation_deg, opt.camera_elevation_max_deg);
    const Eigen::Vector3f eye = gs->scene.world_from_camera.translation();
    EXPECT_NEAR((eye - Eigen::Vector3f(0, 0, t.z())).norm(), gs->camera_distance_m, 1e-4f);
    const Eigen::Vector4f plane = gs->TablePlaneInCamera();
    EXPECT_NEAR(plane.head<3>().norm(), 1.0f, 1e-5f);
    EXPECT_GT(plane.w(), 0.0f);
    // d is the camera's height above the table top.
    EXPECT_NEAR(plane.w(), eye.z() - t.z(), 1e-4f);
    // The object base sits on the plane: its camera-frame origin has height 0.
    const Eigen::Vector3f base = gs->CameraFromObject(0).translation();
    EXPECT_NEAR(plane.head<3>().dot(base) + plane.w(), 0.0f, 1e-4f);
  }
}

TEST(SceneTest, TablePixelsLieOnTheGroundTruthPlane) {
  auto mug = std::make_shared<const Mesh>(*ObjectByName("mug_medium"));
  auto gs = GenerateScene({{"mug", mug}}, SceneOptions(), SensorModel(), 31);
  ASSERT_TRUE(gs.ok());
  auto f = RenderScene(gs->scene, SensorModel(), 1);
  ASSERT_TRUE(f.ok());
  const Eigen::Vector4f plane = gs->TablePlaneInCamera();
  int n = 0, close = 0;
  for (size_t i = 0; i < f->instance_ids.size(); ++i) {
    if (f->instance_ids[i] != kTable) continue;
    const auto& p = (*f->cloud)[i];
    ++n;
    close += std::abs(plane.head<3>().dot(p.getVector3fMap()) + plane.w()) < 0.02f;
  }
  EXPECT_GT(n, 20000);
  EXPECT_GT(close, 0.98 * n);
}

TEST(SceneTest, LookAtCentresTheTarget) {
  const Eigen::Vector3f eye(1, 2, 1.5f), target(0.1f, -0.2f, 0.75f);
  const Eigen::Isometry3f pose = LookAt(eye, target);
  const Eigen::Vector3f t = pose.inverse() * target;
  EXPECT_NEAR(t.x(), 0, 1e-5f);
  EXPECT_NEAR(t.y(), 0, 1e-5f);
  EXPECT_NEAR(t.z(), (target - eye).norm(), 1e-5f);
  // Image y points down: a point above the target has negative y.
  EXPECT_LT((pose.inverse() * (target + Eigen::Vector3f(0, 0, 0.1f))).y(), 0);
  EXPECT_TRUE(pose.linear().isUnitary(1e-5f));
  EXPECT_GT(pose.linear().determinant(), 0.0f);
}

TEST(SceneTest, BadRequestsAreErrors) {
  EXPECT_EQ(GenerateScene({}, SceneOptions(), SensorModel(), 1).status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(GenerateScene({{"x", nullptr}}, SceneOptions(), SensorModel(), 1).status().code(),
            StatusCode::kInvalidArgument);
  auto box = std::make_shared<const Mesh>(MakeBox({0.3f, 0.3f, 0.1f}, {1, 1, 1}));
  ObjectRequest neg{"box", box};
  neg.scale = -1;
  EXPECT_EQ(GenerateScene({neg}, SceneOptions(), SensorModel(), 1).status().code(),
            StatusCode::kInvalidArgument);
  SceneOptions opt;
  opt.camera_distance_min_m = 2;
  opt.camera_distance_max_m = 1;
  EXPECT_EQ(GenerateScene({{"box", box}}, opt, SensorModel(), 1).status().code(),
            StatusCode::kInvalidArgument);
  // Four 42 cm-wide boxes cannot share a 44 cm region without overlap.
  std::vector<ObjectRequest> many(4, ObjectRequest{"box", box});
  EXPECT_EQ(GenerateScene(many, SceneOptions(), SensorModel(), 1).status().code(),
            StatusCode::kResourceExhausted);
}

}  // namespace
}  // namespace mugshot::sim
