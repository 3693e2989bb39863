#include <gtest/gtest.h>
#include <pcl/io/pcd_io.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "mugshot/sim/dataset.h"
#include "mugshot/sim/objects.h"

namespace mugshot::sim {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

class DatasetTest : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = fs::path(::testing::TempDir()) /
            ("mugshot_sim_ds_" +
             std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()));
    fs::remove_all(root_);
  }
  void TearDown() override { fs::remove_all(root_); }

  static std::string Slurp(const fs::path& p) {
    std::ifstream f(p, std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(f), {});
  }

  static json Manifest(const fs::path& dir) {
    return json::parse(Slurp(dir / "manifest.json"));
  }

  // Checks every object's pixels against the cloud and the plane; returns the
  // number of object pixels checked.
  static int CheckFrames(const fs::path& dir, const json& m) {
    int checked = 0;
    for (const auto& fr : m["frames"]) {
      Cloud cloud;
      EXPECT_EQ(pcl::io::loadPCDFile(
                    (dir / fr["file"].get<std::string>()).string(), cloud), 0);
      EXPECT_EQ(cloud.width, 640u);
      EXPECT_EQ(cloud.height, 480u);
      const auto pl = fr["table"]["plane"].get<std::vector<float>>();
      EXPECT_EQ(pl.size(), 4u);
      const Eigen::Vector3f n(pl[0], pl[1], pl[2]);
      EXPECT_NEAR(n.norm(), 1.0f, 1e-4f);
      EXPECT_GT(pl[3], 0.0f);
      std::vector<int> owner(cloud.size(), -1);
      for (const auto& o : fr["objects"]) {
        const auto px = DecodeRle(o["pixels_rle"].get<std::vector<int32_t>>());
        EXPECT_EQ(px.size(), o["pixel_count"].get<size_t>());
        const float h = o["height_m"].get<float>();
        int above = 0;
        for (int32_t i : px) {
          EXPECT_GE(i, 0);
          EXPECT_LT(i, 640 * 480);
          EXPECT_EQ(owner[i], -1) << "pixel claimed twice";
          owner[i] = o["instance_id"].get<int>();
          const auto& p = cloud[i];
          EXPECT_TRUE(std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z));
          const float d = n.dot(p.getVector3fMap()) + pl[3];
          // Noise (a few mm) and the edge smear allow a small margin.
          above += d > -0.01f && d < h + 0.015f;
          ++checked;
        }
        if (!px.empty()) {
          EXPECT_GE(above, 0.99 * px.size()) << o["label"];
        }
        // The object's base origin lies on the plane.
        const auto T = o["camera_from_object"];
        const Eigen::Vector3f t(T[0][3].get<float>(), T[1][3].get<float>(),
                                T[2][3].get<float>());
        EXPECT_NEAR(n.dot(t) + pl[3], 0.0f, 1e-3f);
      }
    }
    return checked;
  }

  fs::path root_;
};

TEST_F(DatasetTest, SingleObjectViewsWithConsistentGroundTruth) {
  DatasetSpec spec;
  spec.objects = {"mug_medium", "teddy_bear"};
  spec.views_per_object = 2;
  spec.seed = 7;
  const fs::path out = root_ / "single";
  ASSERT_TRUE(WriteDataset(spec, out).ok());
  const json m = Manifest(out);
  EXPECT_EQ(m["format"], "mugshot-sim/1");
  EXPECT_EQ(m["seed"].get<uint64_t>(), 7u);
  ASSERT_EQ(m["objects"].size(), 2u);
  ASSERT_EQ(m["frames"].size(), 4u);
  const char* expect_label[] = {"mug_medium", "mug_medium", "teddy_bear", "teddy_bear"};
  for (size_t k = 0; k < 4; ++k) {
    const auto& fr = m["frames"][k];
    EXPECT_TRUE(fs::exists(out / fr["file"].get<std::string>()));
    ASSERT_EQ(fr["objects"].size(), 1u);
    EXPECT_EQ(fr["objects"][0]["label"], expect_label[k]);
    EXPECT_FALSE(fr["objects"][0]["distractor"].get<bool>());
    // Single-object views see the whole object.
    EXPECT_GT(fr["objects"][0]["pixel_count"].get<int>(), 800);
    const float dist = fr["camera"]["distance_m"].get<float>();
    EXPECT_GE(dist, 0.6f);
    EXPECT_LE(dist, 1.4f);
    EXPECT_GT(fr["table"]["pixel_count"].get<int>(), 10000);
  }
  EXPECT_GT(CheckFrames(out, m), 4 * 800);

  // Refuses to clobber, accepts with overwrite.
  EXPECT_EQ(WriteDataset(spec, out).code(), StatusCode::kAlreadyExists);
  spec.overwrite = true;
  EXPECT_TRUE(WriteDataset(spec, out).ok());
}

TEST_F(DatasetTest, MultiObjectScenesWithDistractors) {
  DatasetSpec spec;
  spec.objects = {"paper"};
  spec.objects_per_scene = 3;
  spec.scenes = 2;
  spec.views_per_scene = 2;
  spec.distractors = 1;
  spec.seed = 3;
  spec.compress_pcd = true;
  const fs::path out = root_ / "multi";
  ASSERT_TRUE(WriteDataset(spec, out).ok());
  const json m = Manifest(out);
  ASSERT_EQ(m["objects"].size(), 7u);
  ASSERT_EQ(m["frames"].size(), 4u);
  for (const auto& fr : m["frames"]) {
    ASSERT_EQ(fr["objects"].size(), 4u);
    int distractors = 0;
    for (const auto& o : fr["objects"]) {
      if (o["distractor"].get<bool>()) {
        ++distractors;
        EXPECT_EQ(o["label"].get<std::string>().rfind("distractor:", 0), 0u);
      }
    }
    EXPECT_EQ(distractors, 1);
  }
  // Two views of one scene: same layout, different camera.
  const auto& a = m["frames"][0];
  const auto& b = m["frames"][1];
  EXPECT_EQ(a["scene"], b["scene"]);
  EXPECT_EQ(a["objects"][0]["position_m"], b["objects"][0]["position_m"]);
  EXPECT_NE(a["camera"]["world_from_camera"], b["camera"]["world_from_camera"]);
  EXPECT_NE(a["lighting"]["gain"], b["lighting"]["gain"]);
  EXPECT_GT(CheckFrames(out, m), 1000);
}

TEST_F(DatasetTest, SameSpecSameBytes) {
  DatasetSpec spec;
  spec.objects = {"cow_mug"};
  spec.views_per_object = 1;
  spec.seed = 99;
  ASSERT_TRUE(WriteDataset(spec, root_ / "a").ok());
  ASSERT_TRUE(WriteDataset(spec, root_ / "b").ok());
  spec.seed = 100;
  ASSERT_TRUE(WriteDataset(spec, root_ / "c").ok());
  const std::string pa = Slurp(root_ / "a" / "frame_000000.pcd");
  EXPECT_GT(pa.size(), 640u * 480u * 16u);
  EXPECT_EQ(pa, Slurp(root_ / "b" / "frame_000000.pcd"));
  EXPECT_EQ(Slurp(root_ / "a" / "manifest.json"), Slurp(root_ / "b" / "manifest.json"));
  EXPECT_NE(pa, Slurp(root_ / "c" / "frame_000000.pcd"));
}

TEST_F(DatasetTest, MeshFilesAreObjects) {
  fs::create_directories(root_);
  Mesh box = MakeBox({0.06f, 0.06f, 0.1f}, {0.2f, 0.7f, 0.2f}, 0.01f);
  ASSERT_TRUE(SaveMesh(box, root_ / "green_box.ply").ok());
  auto objs = ResolveObjects({(root_ / "green_box.ply").string(), "bowl"});
  ASSERT_TRUE(objs.ok()) << objs.status();
  ASSERT_EQ(objs->size(), 2u);
  EXPECT_EQ((*objs)[0].label, "green_box");
  EXPECT_NEAR((*objs)[0].mesh->MinCorner().z(), 0.0f, 1e-6f);  // re-based
  EXPECT_EQ((*objs)[1].label, "bowl");

  // A mesh in millimetres is refused with a hint.
  Mesh mm = box;
  TransformMesh(mm, Eigen::Affine3f(Eigen::Scaling(1000.0f)));
  ASSERT_TRUE(SaveMesh(mm, root_ / "mm.obj").ok());
  EXPECT_EQ(ResolveObjects({(root_ / "mm.obj").string()}).status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(ResolveObjects({(root_ / "absent.ply").string()}).status().code(),
            StatusCode::kInvalidArgument);
}

TEST_F(DatasetTest, BadSpecsAreErrors) {
  DatasetSpec spec;
  EXPECT_EQ(WriteDataset(spec, root_ / "x").code(), StatusCode::kInvalidArgument);
  spec.objects = {"unicorn"};
  EXPECT_EQ(WriteDataset(spec, root_ / "x").code(), StatusCode::kInvalidArgument);
  spec.objects = {"mug_big", "mug_big"};
  EXPECT_EQ(WriteDataset(spec, root_ / "x").code(), StatusCode::kInvalidArgument);
  spec.objects = {"mug_big"};
  spec.objects_per_scene = 5;
  EXPECT_EQ(WriteDataset(spec, root_ / "x").code(), StatusCode::kInvalidArgument);
  spec.objects_per_scene = 1;
  spec.views_per_object = 0;
  EXPECT_EQ(WriteDataset(spec, root_ / "x").code(), StatusCode::kInvalidArgument);
  EXPECT_FALSE(fs::exists(root_ / "x" / "manifest.json"));
}

TEST(RleTest, RoundTrip) {
  const std::vector<int32_t> px = {3, 4, 5, 9, 11, 12, 640, 641};
  const auto rle = EncodeRle(px);
  EXPECT_EQ(rle, (std::vector<int32_t>{3, 3, 9, 1, 11, 2, 640, 2}));
  EXPECT_EQ(DecodeRle(rle), px);
  EXPECT_TRUE(EncodeRle({}).empty());
}

}  // namespace
}  // namespace mugshot::sim
