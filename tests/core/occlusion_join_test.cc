// Tests of internal::JoinOccludedParts: a real Kinect frame whose box is
// split by a cylinder in front of it (mOSD learn30, per-point ground
// truth), and ray-cast frames (tests/support/pinhole_frame.h) where two
// different boxes stand behind one.
#include "occlusion_join.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <vector>

#include "mugshot/core/segmentation.h"
#include "mosd_frame.h"
#include "pinhole_frame.h"
#include "test_data.h"

namespace mugshot {
namespace {

using testing::PinholeFrame;

ObjectCluster ClusterOf(const Cloud& scene, std::vector<int> idx) {
  ObjectCluster c;
  c.cloud.reset(new Cloud);
  for (int i : idx) c.cloud->push_back(scene[i]);
  c.indices = std::move(idx);
  return c;
}

// mOSD learn30: a box behind a cylinder that stands in front of its middle.
// Without the join the box comes back as its left and right parts (best
// IoU about 0.56); with it, as one.
TEST(OcclusionJoinDataTest, BoxBehindACylinderIsOneObject) {
  MUGSHOT_REQUIRE_DATA("mosd/more/learn30.pcd");
  testing::MosdFrame frame;
  ASSERT_TRUE(testing::LoadMosdFrame(testing::DataPath("mosd/more/learn30.pcd"), &frame));
  auto seg = SegmentScene(frame.scene, SegmentationOptions{});
  ASSERT_TRUE(seg.ok()) << seg.status();
  ASSERT_EQ(frame.objects.size(), 2u);
  for (const auto& [id, points] : frame.objects) {
    const double best = testing::BestIou(points, seg->objects);
    std::printf("[figure] learn30 object %d: best IoU %.3f\n", id, best);
    EXPECT_GE(best, 0.85) << "object " << id;
  }
}

// Two boxes of different depth behind a nearer one: the gap between them is
// the front box, but the surface does not continue across it (one back box
// stands 15 cm behind the other), so they stay apart. The same boxes at the
// same depth, one surface, are joined.
TEST(OcclusionJoinTest, JoinsOnlyWhereTheSurfaceContinues) {
  for (const bool aligned : {false, true}) {
    const float z_right = aligned ? 1.00f : 1.15f;
    const std::vector<PinholeFrame::Box> boxes = {
        {-0.20f, -0.02f, 1.00f, 1.10f, 0.12f},           // back left
        {0.02f, 0.20f, z_right, z_right + 0.10f, 0.12f},  // back right
        {-0.05f, 0.05f, 0.75f, 0.82f, 0.20f},            // in front
    };
    const PinholeFrame frame(640, 480, 0.30f, boxes);
    std::vector<std::vector<int>> parts(3);
    for (std::size_t i = 0; i < frame.box_of.size(); ++i) {
      if (frame.box_of[i] >= 0 && frame.box_height[i] >= 0.008f) {
        parts[frame.box_of[i]].push_back(static_cast<int>(i));
      }
    }
    std::vector<ObjectCluster> in;
    for (auto& p : parts) in.push_back(ClusterOf(frame.cloud, p));
    const auto out = internal::JoinOccludedParts(frame.cloud, in,
                                                 internal::OcclusionRule{});
    EXPECT_EQ(out.size(), aligned ? 2u : 3u) << "aligned " << aligned;
  }
}

TEST(OcclusionJoinTest, UnorganizedInputIsUnchanged) {
  Cloud scene;
  scene.resize(10);
  std::vector<ObjectCluster> in{ClusterOf(scene, {1, 2}), ClusterOf(scene, {5})};
  const auto out = internal::JoinOccludedParts(scene, in, internal::OcclusionRule{});
  ASSERT_EQ(out.size(), 2u);
  EXPECT_EQ(out[0].indices, in[0].indices);
}

}  // namespace
}  // namespace mugshot
