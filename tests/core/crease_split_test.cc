// Tests of internal::SplitAtCreases on ray-cast frames
// (tests/support/pinhole_frame.h) of boxes that touch or stand on each
// other, whose every pixel is known to belong to one box: the cluster given
// is every box pixel at least 8 mm above the table (what the segmentation
// joins into one cluster when boxes touch).
#include "crease_split.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <map>
#include <set>
#include <string>
#include <vector>

#include "mugshot/core/segmentation.h"
#include "mugshot/sim/objects.h"
#include "mugshot/sim/render.h"
#include "mugshot/sim/scene.h"
#include "mosd_frame.h"
#include "pinhole_frame.h"
#include "test_data.h"

namespace mugshot {
namespace {

using testing::PinholeFrame;

// The camera looks along +z, 0.3 m above the table (y down): about 20
// degrees from above at 0.8 m, so the top of a lower box shows in front of
// an upper one.
constexpr float kTableY = 0.3f;

// Every box pixel 8 mm or more above the table, as one cluster, split.
SceneSegmentation SplitBoxes(const PinholeFrame& frame) {
  ObjectCluster all;
  all.cloud.reset(new Cloud);
  for (std::size_t i = 0; i < frame.box_of.size(); ++i) {
    if (frame.box_of[i] < 0 || frame.box_height[i] < 0.008f) continue;
    all.indices.push_back(static_cast<int>(i));
    all.cloud->push_back(frame.cloud[i]);
  }
  SceneSegmentation seg;
  seg.plane.coefficients = Eigen::Vector4f(0, -1, 0, kTableY);
  seg.objects = internal::SplitAtCreases(frame.cloud, {all},
                                         seg.plane.coefficients,
                                         internal::CreaseRule{});
  return seg;
}

// mOSD learn17: a box standing on a box, on a real Kinect frame with
// per-point ground truth (label / 10 = object). The organized path joins
// them in one component; the crease between the lower top and the upper
// box's sides parts them. Each object's best IoU with a returned object.
// Every labelled object of a real mOSD frame matched by its own segment at
// IoU >= 0.85.
void ExpectEveryObjectSegmented(const std::string& rel, std::size_t objects) {
  testing::MosdFrame frame;
  ASSERT_TRUE(testing::LoadMosdFrame(testing::DataPath(rel), &frame)) << rel;
  auto seg = SegmentScene(frame.scene, SegmentationOptions{});
  ASSERT_TRUE(seg.ok()) << seg.status();
  ASSERT_EQ(frame.objects.size(), objects) << rel;
  std::set<int> matched;
  for (const auto& [id, points] : frame.objects) {
    int best_object = -1;
    const double best = testing::BestIou(points, seg->objects, &best_object);
    std::printf("[figure] %s object %d: best IoU %.3f\n", rel.c_str(), id,
                best);
    EXPECT_GE(best, 0.85) << rel << " object " << id;
    matched.insert(best_object);
  }
  EXPECT_EQ(matched.size(), objects) << rel << ": two objects matched one segment";
}

// A box on a box, the upper one set back: a concave crease between them.
TEST(CreaseSplitDataTest, StackedBoxesOnARealFrameAreTwoObjects) {
  MUGSHOT_REQUIRE_DATA("mosd/learn17.pcd");
  ExpectEveryObjectSegmented("mosd/learn17.pcd", 2);
}

// A box standing on a flat box with its front flush with the lower box's,
// so that one plane runs from the table up; the lower box's top shows on
// both sides (SplitAtSupportLevel). learn21 adds an upright box behind;
// learn25 lies a box across the corner of another.
TEST(CreaseSplitDataTest, ABoxFlushOnAFlatBoxIsTwoObjects) {
  MUGSHOT_REQUIRE_DATA("mosd/more/learn19.pcd");
  ExpectEveryObjectSegmented("mosd/more/learn19.pcd", 2);
  ExpectEveryObjectSegmented("mosd/more/learn21.pcd", 3);
  ExpectEveryObjectSegmented("mosd/learn25.pcd", 2);
}

TEST(CreaseSplitTest, ConvexObjectsAreNeverSplit) {
  // One box at a time, at several places and sizes: its edges are convex.
  int frames = 0;
  for (float x : {-0.15f, 0.0f, 0.12f}) {
    for (float h : {0.05f, 0.12f, 0.25f}) {
      const std::vector<PinholeFrame::Box> boxes = {
          {x - 0.07f, x + 0.07f, 0.78f, 0.9f, h}};
      const PinholeFrame frame(640, 480, kTableY, boxes);
      EXPECT_EQ(SplitBoxes(frame).objects.size(), 1u)
          << "x " << x << " h " << h;
      ++frames;
    }
  }
  EXPECT_EQ(frames, 9);
}

// A mug is one object from every side: seen with its handle towards the
// sensor it creases concavely down both sides of the handle, and its two
// halves each stand on the table beside the other, but they lie on one
// circle (OneSolidOfRevolution). Views drawn at random by the scene
// generator (fixed seeds), the paper's handled mug, through SegmentScene.
TEST(CreaseSplitTest, AHandledMugIsOneObjectFromEveryView) {
  auto mesh = sim::ObjectByName("robot_mug_white");
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  const auto shared = std::make_shared<const sim::Mesh>(std::move(mesh).value());
  const sim::SensorModel sensor;
  sim::SceneOptions options;
  options.clutter = false;
  int views = 0;
  for (uint64_t seed = 1; seed <= 60; ++seed) {
    auto scene = sim::GenerateScene({{"robot_mug_white", shared}}, options,
                                    sensor, seed);
    ASSERT_TRUE(scene.ok()) << scene.status();
    auto frame = sim::RenderScene(scene->scene, sensor, seed);
    ASSERT_TRUE(frame.ok()) << frame.status();
    std::vector<int> mug;
    for (std::size_t i = 0; i < frame->instance_ids.size(); ++i) {
      if (frame->instance_ids[i] == sim::kFirstObject) mug.push_back(int(i));
    }
    if (mug.size() < 500) continue;  // the view barely shows it
    ++views;
    auto seg = SegmentScene(*frame->cloud, SegmentationOptions{});
    ASSERT_TRUE(seg.ok()) << seg.status();
    int holding = 0;  // objects that hold a sixth of the mug or more
    const std::set<int> truth(mug.begin(), mug.end());
    for (const ObjectCluster& o : seg->objects) {
      int inside = 0;
      for (int i : o.indices) inside += truth.count(i);
      holding += inside * 6 >= static_cast<int>(mug.size());
    }
    EXPECT_EQ(holding, 1) << "seed " << seed << ": the mug in " << holding
                          << " objects, camera "
                          << scene->camera_elevation_deg << " deg up, "
                          << scene->camera_azimuth_deg << " deg round";
  }
  EXPECT_GE(views, 50);
}

TEST(CreaseSplitTest, UnorganizedInputIsUnchanged) {
  Cloud scene;  // height 1
  scene.resize(10);
  ObjectCluster c;
  c.indices = {1, 2, 3};
  c.cloud.reset(new Cloud);
  std::vector<ObjectCluster> in{c};
  const auto out = internal::SplitAtCreases(scene, in, Eigen::Vector4f(0, -1, 0, 0.6f),
                                            internal::CreaseRule{});
  ASSERT_EQ(out.size(), 1u);
  EXPECT_EQ(out[0].indices, c.indices);
}

}  // namespace
}  // namespace mugshot
