// Tests of SegmentScene: synthetic scenes with exactly known answers, then the
// real sensor frames (mOSD with ground-truth labels, two PCL test scenes).
#include "mugshot/core/segmentation.h"

#include <gtest/gtest.h>
#include <pcl/common/io.h>
#include <pcl/io/pcd_io.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <map>
#include <random>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "mugshot/core/classifier.h"
#include "mugshot/core/pipeline.h"
#include "pinhole_frame.h"
#include "test_data.h"

namespace mugshot {
namespace {

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

Point MakePoint(const Eigen::Vector3f& p) {
  Point q;
  q.x = p.x();
  q.y = p.y();
  q.z = p.z();
  q.r = q.g = q.b = 128;
  return q;
}

float SignedDistance(const Plane& plane, const Point& p) {
  return plane.coefficients.head<3>().dot(p.getVector3fMap()) +
         plane.coefficients[3];
}

// A plane through `origin` with unit `normal` (pointing at the sensor) and
// an in-plane frame, for placing patches and boxes in plane coordinates.
struct PlaneFrame {
  Eigen::Vector3f origin, normal, a, b;
  PlaneFrame(const Eigen::Vector3f& o, const Eigen::Vector3f& n)
      : origin(o), normal(n.normalized()) {
    a = normal.cross(Eigen::Vector3f::UnitZ()).normalized();
    if (!a.allFinite() || a.norm() < 0.5f) {
      a = normal.cross(Eigen::Vector3f::UnitX()).normalized();
    }
    b = normal.cross(a);
  }
  Eigen::Vector3f At(float s, float t, float h) const {
    return origin + s * a + t * b + h * normal;
  }
};

class Scene {
 public:
  explicit Scene(unsigned seed) : rng_(seed) {}

  // A rectangular patch [s0,s1] x [t0,t1] of the plane, one point per
  // `step`, with Gaussian noise along the normal.
  void AddPatch(const PlaneFrame& f, float s0, float s1, float t0, float t1,
                float step, float noise) {
    std::normal_distribution<float> n(0.0f, noise);
    for (float s = s0; s <= s1 + 1e-6f; s += step) {
      for (float t = t0; t <= t1 + 1e-6f; t += step) {
        cloud.push_back(MakePoint(f.At(s, t, noise > 0 ? n(rng_) : 0.0f)));
      }
    }
  }

  // A box standing on the plane, centred at (s, t), sizes ws x wt x h. Its
  // top and four sides are sampled, the sides only from `from_h` up: lower
  // points would be (correctly) indistinguishable from the plane. Returns the
  // number of points added.
  int AddBox(const PlaneFrame& f, float s, float t, float ws, float wt, float h,
             float step, float from_h) {
    const size_t before = cloud.size();
    std::uniform_real_distribution<float> jitter(-0.0005f, 0.0005f);
    auto add = [&](float ss, float tt, float hh) {
      cloud.push_back(MakePoint(
          f.At(ss + jitter(rng_), tt + jitter(rng_), hh + jitter(rng_))));
    };
    const int ns = static_cast<int>(std::round(ws / step));
    const int nt = static_cast<int>(std::round(wt / step));
    const int nh = static_cast<int>(std::floor((h - from_h) / step));
    for (int i = 0; i <= ns; ++i) {
      for (int j = 0; j <= nt; ++j) {
        add(s - ws / 2 + i * step, t - wt / 2 + j * step, h);
      }
    }
    for (int k = 0; k < nh; ++k) {
      const float hh = from_h + k * step;
      for (int i = 0; i <= ns; ++i) {
        add(s - ws / 2 + i * step, t - wt / 2, hh);
        add(s - ws / 2 + i * step, t + wt / 2, hh);
      }
      for (int j = 1; j < nt; ++j) {
        add(s - ws / 2, t - wt / 2 + j * step, hh);
        add(s + ws / 2, t - wt / 2 + j * step, hh);
      }
    }
    return static_cast<int>(cloud.size() - before);
  }

  Cloud cloud;

 private:
  std::mt19937 rng_;
};

// --- Bad input ---------------------------------------------------------------

TEST(SegmentSceneTest, EmptyCloudIsInvalidArgument) {
  Cloud empty;
  auto result = SegmentScene(empty, SegmentationOptions{});
  ASSERT_FALSE(result.ok());
  EXPECT_EQ(result.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(result.status().message().find("empty"), std::string::npos)
      << result.status();
}

TEST(SegmentSceneTest, AllNaNOrganizedCloudIsInvalidArgument) {
  Cloud nan_cloud(640, 480);
  for (auto& p : nan_cloud.points) p.x = p.y = p.z = kNaN;
  nan_cloud.is_dense = false;
  auto result = SegmentScene(nan_cloud, SegmentationOptions{});
  ASSERT_FALSE(result.ok());
  EXPECT_EQ(result.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(result.status().message().find("0 finite points"),
            std::string::npos)
      << result.status();
}

TEST(SegmentSceneTest, TooFewFinitePointsIsInvalidArgument) {
  Cloud cloud(640, 480);
  for (auto& p : cloud.points) p.x = p.y = p.z = kNaN;
  // 100 finite points < min_cluster_points (150).
  for (int i = 0; i < 100; ++i) {
    cloud.points[i * 7] = MakePoint({0.01f * i, 0.0f, 1.0f});
  }
  auto result = SegmentScene(cloud, SegmentationOptions{});
  ASSERT_FALSE(result.ok());
  EXPECT_EQ(result.status().code(), StatusCode::kInvalidArgument);
}

TEST(SegmentSceneTest, PointsOutOfRangeDoNotCount) {
  Scene scene(7);
  PlaneFrame far({0, 0, 5.0f}, {0, 0, -1});
  scene.AddPatch(far, -0.5f, 0.5f, -0.5f, 0.5f, 0.01f, 0.0f);
  auto result = SegmentScene(scene.cloud, SegmentationOptions{});  // 3 m
  ASSERT_FALSE(result.ok());
  EXPECT_EQ(result.status().code(), StatusCode::kInvalidArgument);
}

TEST(SegmentSceneTest, BadOptionsAreInvalidArgument) {
  Scene scene(1);
  PlaneFrame floor({0, 0.4f, 1.2f}, {0, -1, 0});
  scene.AddPatch(floor, -0.3f, 0.3f, -0.3f, 0.3f, 0.01f, 0.001f);
  SegmentationOptions o;
  o.min_object_height_m = 0.7f;  // above max_object_height_m
  EXPECT_EQ(SegmentScene(scene.cloud, o).status().code(),
            StatusCode::kInvalidArgument);
  o = SegmentationOptions{};
  o.cluster_tolerance_m = kNaN;
  EXPECT_EQ(SegmentScene(scene.cloud, o).status().code(),
            StatusCode::kInvalidArgument);
  o = SegmentationOptions{};
  o.voxel_leaf_m = -1.0f;
  EXPECT_EQ(SegmentScene(scene.cloud, o).status().code(),
            StatusCode::kInvalidArgument);
}

// --- Synthetic scenes --------------------------------------------------------

TEST(SegmentSceneTest, PlaneWithoutObjectsHasZeroObjects) {
  Scene scene(11);
  PlaneFrame floor({0, 0.4f, 1.2f}, Eigen::Vector3f(0, -1, -0.5f));
  scene.AddPatch(floor, -0.5f, 0.5f, -0.5f, 0.5f, 0.005f, 0.0015f);
  auto result = SegmentScene(scene.cloud, SegmentationOptions{});
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_TRUE(result->objects.empty());
  const Eigen::Vector3f n = result->plane.coefficients.head<3>();
  EXPECT_NEAR(n.norm(), 1.0f, 1e-4f);
  EXPECT_GT(n.dot(floor.normal), 0.999f);
  EXPECT_GT(result->plane.coefficients[3], 0.0f);
  // Noise is 1.5 mm against a 1 cm threshold: essentially all points.
  EXPECT_GE(result->plane.inlier_count,
            static_cast<int>(0.99 * scene.cloud.size()));
}

TEST(SegmentSceneTest, TiltedPlaneWithTwoBoxes) {
  Scene scene(42);
  // Normal tilted ~37 degrees from the optical axis, towards the sensor.
  PlaneFrame table({0.05f, 0.35f, 1.3f}, Eigen::Vector3f(0.2f, -0.8f, -0.6f));
  scene.AddPatch(table, -0.5f, 0.5f, -0.5f, 0.5f, 0.005f, 0.001f);
  const size_t plane_points = scene.cloud.size();
  const int big =
      scene.AddBox(table, -0.15f, 0.05f, 0.12f, 0.09f, 0.14f, 0.004f, 0.015f);
  const int small =
      scene.AddBox(table, 0.2f, -0.1f, 0.06f, 0.06f, 0.06f, 0.004f, 0.015f);
  ASSERT_GT(big, small);

  auto result = SegmentScene(scene.cloud, SegmentationOptions{});
  ASSERT_TRUE(result.ok()) << result.status();
  const Eigen::Vector3f n = result->plane.coefficients.head<3>();
  EXPECT_GT(n.dot(table.normal), 0.999f);
  EXPECT_NEAR(result->plane.coefficients[3], -table.normal.dot(table.origin),
              0.003f);
  ASSERT_EQ(result->objects.size(), 2u);
  const ObjectCluster& first = result->objects[0];
  const ObjectCluster& second = result->objects[1];
  EXPECT_EQ(static_cast<int>(first.indices.size()), big);
  EXPECT_EQ(static_cast<int>(second.indices.size()), small);
  // The big box was added right after the plane, then the small one.
  for (int i : first.indices) {
    ASSERT_GE(i, static_cast<int>(plane_points));
    ASSERT_LT(i, static_cast<int>(plane_points) + big);
  }
  for (int i : second.indices) {
    ASSERT_GE(i, static_cast<int>(plane_points) + big);
  }
  ASSERT_EQ(first.cloud->size(), first.indices.size());
  for (size_t k = 0; k < first.indices.size(); ++k) {
    EXPECT_EQ(first.cloud->points[k].getVector3fMap(),
              scene.cloud[first.indices[k]].getVector3fMap());
  }
}

TEST(SegmentSceneTest, OrganizedInputIndicesAreFullResolution) {
  // The two-box scene scattered into an organized 640x480 frame with NaN
  // elsewhere: returned indices must address the organized frame.
  Scene scene(5);
  PlaneFrame table({0, 0.35f, 1.2f}, Eigen::Vector3f(0, -0.8f, -0.6f));
  scene.AddPatch(table, -0.3f, 0.3f, -0.3f, 0.3f, 0.005f, 0.001f);
  const size_t plane_points = scene.cloud.size();
  const int box =
      scene.AddBox(table, 0.0f, 0.0f, 0.1f, 0.1f, 0.1f, 0.004f, 0.015f);
  Cloud organized(640, 480);
  for (auto& p : organized.points) p.x = p.y = p.z = kNaN;
  organized.is_dense = false;
  ASSERT_LT(scene.cloud.size() * 2, organized.size());
  for (size_t i = 0; i < scene.cloud.size(); ++i) {
    organized.points[2 * i + 1] = scene.cloud[i];
  }
  auto result = SegmentScene(organized, SegmentationOptions{});
  ASSERT_TRUE(result.ok()) << result.status();
  ASSERT_EQ(result->objects.size(), 1u);
  const auto& idx = result->objects[0].indices;
  ASSERT_EQ(static_cast<int>(idx.size()), box);
  EXPECT_EQ(idx.front(), static_cast<int>(2 * plane_points + 1));
  EXPECT_EQ(idx.back(), static_cast<int>(2 * (plane_points + box - 1) + 1));
}

TEST(SegmentSceneTest, NoVoxelGridGivesTheSameBoxes) {
  Scene scene(9);
  PlaneFrame table({0, 0.35f, 1.2f}, Eigen::Vector3f(0, -0.8f, -0.6f));
  scene.AddPatch(table, -0.3f, 0.3f, -0.3f, 0.3f, 0.005f, 0.001f);
  const int a =
      scene.AddBox(table, -0.1f, 0.0f, 0.08f, 0.08f, 0.12f, 0.004f, 0.015f);
  const int b =
      scene.AddBox(table, 0.12f, 0.05f, 0.05f, 0.05f, 0.05f, 0.004f, 0.015f);
  SegmentationOptions o;
  o.voxel_leaf_m = 0.0f;
  auto result = SegmentScene(scene.cloud, o);
  ASSERT_TRUE(result.ok()) << result.status();
  ASSERT_EQ(result->objects.size(), 2u);
  EXPECT_EQ(static_cast<int>(result->objects[0].indices.size()), a);
  EXPECT_EQ(static_cast<int>(result->objects[1].indices.size()), b);
}

TEST(SegmentSceneTest, PrefersTableOverBiggerWallBehindIt) {
  Scene scene(3);
  // A wall 2 m away, much larger than the table (and with more points),
  // and a small horizontal table (y down, so its normal is -y) whose back
  // edge touches the wall. Two boxes stand on the table 25-45 cm in front
  // of the wall: within max_object_height_m of the wall, but not touching
  // it.
  PlaneFrame wall({0, 0, 2.0f}, {0, 0, -1});
  scene.AddPatch(wall, -1.2f, 1.2f, -0.8f, 0.6f, 0.008f, 0.001f);
  const size_t wall_points = scene.cloud.size();
  PlaneFrame table({0, 0.3f, 1.7f}, {0, -1, 0});
  scene.AddPatch(table, -0.3f, 0.3f, -0.3f, 0.3f, 0.005f, 0.001f);
  const size_t table_points = scene.cloud.size() - wall_points;
  ASSERT_GT(wall_points, 3 * table_points);
  // PlaneFrame's in-plane axes for normal -y: a = -y x z = -x, b = -y x a.
  const int box1 =
      scene.AddBox(table, -0.12f, 0.0f, 0.1f, 0.1f, 0.12f, 0.004f, 0.015f);
  const int box2 =
      scene.AddBox(table, 0.12f, 0.05f, 0.06f, 0.06f, 0.08f, 0.004f, 0.015f);
  for (size_t i = wall_points + table_points; i < scene.cloud.size(); ++i) {
    ASSERT_LT(scene.cloud[i].z, 1.76f);  // boxes stay clear of the wall
  }

  auto result = SegmentScene(scene.cloud, SegmentationOptions{});
  ASSERT_TRUE(result.ok()) << result.status();
  const Eigen::Vector3f n = result->plane.coefficients.head<3>();
  EXPECT_GT(n.dot(Eigen::Vector3f(0, -1, 0)), 0.999f) << n.transpose();
  EXPECT_NEAR(result->plane.coefficients[3], 0.3f, 0.003f);
  ASSERT_EQ(result->objects.size(), 2u);
  EXPECT_EQ(static_cast<int>(result->objects[0].indices.size()), box1);
  EXPECT_EQ(static_cast<int>(result->objects[1].indices.size()), box2);
}

TEST(SegmentSceneTest, ClusterSizeLimitsCountFullResolutionPoints) {
  Scene scene(13);
  PlaneFrame table({0, 0.35f, 1.2f}, Eigen::Vector3f(0, -0.8f, -0.6f));
  scene.AddPatch(table, -0.3f, 0.3f, -0.3f, 0.3f, 0.005f, 0.001f);
  const int a =
      scene.AddBox(table, -0.1f, 0.0f, 0.08f, 0.08f, 0.12f, 0.004f, 0.015f);
  const int b =
      scene.AddBox(table, 0.12f, 0.05f, 0.05f, 0.05f, 0.05f, 0.004f, 0.015f);
  ASSERT_GT(a, b + 2);
  SegmentationOptions o;
  o.min_cluster_points = b + 1;  // drops the small box
  auto result = SegmentScene(scene.cloud, o);
  ASSERT_TRUE(result.ok()) << result.status();
  ASSERT_EQ(result->objects.size(), 1u);
  EXPECT_EQ(static_cast<int>(result->objects[0].indices.size()), a);
  o = SegmentationOptions{};
  o.max_cluster_points = a - 1;  // drops the big box
  result = SegmentScene(scene.cloud, o);
  ASSERT_TRUE(result.ok()) << result.status();
  ASSERT_EQ(result->objects.size(), 1u);
  EXPECT_EQ(static_cast<int>(result->objects[0].indices.size()), b);
}

TEST(SegmentSceneTest, ConcurrentCallsAgreeWithASerialCall) {
  Scene scene(21);
  PlaneFrame table({0, 0.35f, 1.2f}, Eigen::Vector3f(0.1f, -0.8f, -0.6f));
  scene.AddPatch(table, -0.4f, 0.4f, -0.4f, 0.4f, 0.005f, 0.0015f);
  scene.AddBox(table, -0.1f, 0.0f, 0.08f, 0.08f, 0.12f, 0.004f, 0.015f);
  scene.AddBox(table, 0.15f, 0.1f, 0.05f, 0.07f, 0.05f, 0.004f, 0.015f);
  auto serial = SegmentScene(scene.cloud, SegmentationOptions{});
  ASSERT_TRUE(serial.ok()) << serial.status();
  ASSERT_EQ(serial->objects.size(), 2u);

  std::vector<std::vector<std::vector<int>>> seen(4);
  std::vector<std::thread> threads;
  for (size_t t = 0; t < seen.size(); ++t) {
    threads.emplace_back([&, t] {
      for (int rep = 0; rep < 3; ++rep) {
        auto r = SegmentScene(scene.cloud, SegmentationOptions{});
        if (!r.ok()) return;
        for (const auto& o : r->objects) seen[t].push_back(o.indices);
      }
    });
  }
  for (auto& th : threads) th.join();
  for (const auto& per_thread : seen) {
    ASSERT_EQ(per_thread.size(), 3 * serial->objects.size());
    for (size_t k = 0; k < per_thread.size(); ++k) {
      EXPECT_EQ(per_thread[k], serial->objects[k % 2].indices);
    }
  }
}

// --- Organized (pinhole) frames ---------------------------------------------

using testing::PinholeFrame;

const std::vector<PinholeFrame::Box> kTwoBoxes = {
    {-0.25f, -0.13f, 1.10f, 1.20f, 0.15f},  // tall box, left
    {0.05f, 0.13f, 1.00f, 1.08f, 0.07f},    // short box, right
};

// Checks that cluster `c` is box `b`: every index shows the box, and at
// least 90 % of the box pixels 1 cm or more above the table (clear of the
// 8 mm minimum height) are in it; the rest are side faces seen so obliquely
// that their pixels lie more than the tolerance apart (Euclidean
// clustering drops them too, see AgreesWithTheVoxelPathOnTheSamePoints).
void ExpectClusterIsBox(const PinholeFrame& frame, const ObjectCluster& c,
                        int b) {
  std::set<int> in(c.indices.begin(), c.indices.end());
  for (int i : c.indices) ASSERT_EQ(frame.box_of[i], b) << i;
  int missing = 0, box_pixels = 0;
  for (size_t i = 0; i < frame.box_of.size(); ++i) {
    if (frame.box_of[i] != b || frame.box_height[i] < 0.01f) continue;
    // The top faces are seen at ~8 degrees: their pixel rows lie ~3 cm
    // apart, beyond the tolerance, and Euclidean clustering keeps only the
    // rows within kAttachTolerances of the front face. Count side faces.
    if (frame.box_height[i] > kTwoBoxes[b].height - 0.001f) continue;
    ++box_pixels;
    missing += in.count(static_cast<int>(i)) ? 0 : 1;
  }
  EXPECT_LE(missing, 0.1 * box_pixels) << "box " << b;
  std::printf("[figure] organized frame: box %d cluster %zu points, %d of %d "
              "box pixels >= 1 cm missing\n",
              b, c.indices.size(), missing, box_pixels);
  ASSERT_EQ(c.cloud->size(), c.indices.size());
  for (size_t k = 0; k < c.indices.size(); ++k) {
    EXPECT_EQ(c.cloud->points[k].getVector3fMap(),
              frame.cloud[c.indices[k]].getVector3fMap());
  }
}

TEST(SegmentSceneOrganizedTest, PinholeFrameGivesExactBoxes) {
  const PinholeFrame frame(320, 240, 0.30f, kTwoBoxes);
  auto result = SegmentScene(frame.cloud, SegmentationOptions{});
  ASSERT_TRUE(result.ok()) << result.status();
  const Eigen::Vector3f n = result->plane.coefficients.head<3>();
  EXPECT_GT(n.dot(Eigen::Vector3f(0, -1, 0)), 0.9999f) << n.transpose();
  EXPECT_NEAR(result->plane.coefficients[3], 0.30f, 0.001f);
  ASSERT_EQ(result->objects.size(), 2u);
  // The tall box is nearer the camera's centre of view and larger.
  ExpectClusterIsBox(frame, result->objects[0], 0);
  ExpectClusterIsBox(frame, result->objects[1], 1);
  std::printf("[figure] organized frame 320x240: clusters %zu, %zu points\n",
              result->objects[0].indices.size(),
              result->objects[1].indices.size());
}

// At VGA (f = 525 px, the focal length min_cluster_points is meant for) the
// two paths make the same decisions. At lower resolution they may not: the
// organized path knows the camera and scales the limit (see
// SmallObjectAtLowResolutionIsKept).
TEST(SegmentSceneOrganizedTest, AgreesWithTheVoxelPathOnTheSamePoints) {
  const PinholeFrame frame(640, 480, 0.30f, kTwoBoxes);
  Cloud flat;  // the same points, unorganized: the voxel path
  for (const auto& p : frame.cloud) {
    if (std::isfinite(p.z)) flat.push_back(p);
  }
  auto organized = SegmentScene(frame.cloud, SegmentationOptions{});
  auto voxel = SegmentScene(flat, SegmentationOptions{});
  ASSERT_TRUE(organized.ok()) << organized.status();
  ASSERT_TRUE(voxel.ok()) << voxel.status();
  ASSERT_EQ(organized->objects.size(), voxel->objects.size());
  for (size_t c = 0; c < voxel->objects.size(); ++c) {
    const double a = organized->objects[c].indices.size();
    const double b = voxel->objects[c].indices.size();
    EXPECT_NEAR(a / b, 1.0, 0.01) << "cluster " << c;
  }
  EXPECT_GT(organized->plane.coefficients.head<3>().dot(
                voxel->plane.coefficients.head<3>()),
            0.9999f);
  EXPECT_NEAR(organized->plane.inlier_count, voxel->plane.inlier_count,
              0.01 * voxel->plane.inlier_count);
}

// A depth shadow: a 2-pixel NaN stripe (~9 mm at 1.1 m, under the 15 mm
// tolerance) down the middle of the tall box. Euclidean clustering joins
// the two halves across it, so the pixel-grid clustering must too.
TEST(SegmentSceneOrganizedTest, NarrowShadowDoesNotSplitAnObject) {
  for (const int stripe : {2}) {
    PinholeFrame frame(320, 240, 0.30f, kTwoBoxes);
    // Columns of the tall box's front face in the image.
    int u0 = 320, u1 = -1;
    for (int v = 0; v < 240; ++v) {
      for (int u = 0; u < 320; ++u) {
        if (frame.box_of[v * 320 + u] == 0) {
          u0 = std::min(u0, u);
          u1 = std::max(u1, u);
        }
      }
    }
    ASSERT_GT(u1 - u0, 20);
    const int mid = (u0 + u1) / 2;
    for (int v = 0; v < 240; ++v) {
      for (int u = mid; u < mid + stripe; ++u) {
        Point& p = frame.cloud.at(u, v);
        p.x = p.y = p.z = kNaN;
        frame.box_of[v * 320 + u] = -1;
      }
    }
    auto result = SegmentScene(frame.cloud, SegmentationOptions{});
    ASSERT_TRUE(result.ok()) << result.status();
    int tall_clusters = 0;
    for (const auto& o : result->objects) {
      tall_clusters += frame.box_of[o.indices.front()] == 0 ? 1 : 0;
    }
    EXPECT_EQ(tall_clusters, 1) << "stripe " << stripe;
  }
}

// A long low divider from below the image's bottom edge to beyond the 3 m
// range cuts the visible table in two (pixels, and the divider's shadow in
// plane coordinates); a box on the smaller side still stands on the table.
// Found in mugshot eval's multi-object set (frame 12 of seed 9): a row of
// mugs in front of a box hid half the table, and the objects beyond the
// row were dropped as "outside the table". Both paths must keep it.
TEST(SegmentSceneOrganizedTest, ObjectBeyondARowThatSplitsTheTableIsKept) {
  const std::vector<PinholeFrame::Box> boxes = {
      {0.06f, 0.10f, 0.20f, 3.50f, 0.12f},    // divider
      {0.30f, 0.40f, 1.00f, 1.10f, 0.07f},    // object on the smaller side
      {-0.30f, -0.20f, 1.00f, 1.10f, 0.07f},  // object on the larger side
  };
  const PinholeFrame frame(320, 240, 0.30f, boxes);
  Cloud flat;
  std::vector<int> flat_box;
  for (size_t i = 0; i < frame.cloud.size(); ++i) {
    if (!std::isfinite(frame.cloud[i].z)) continue;
    flat.push_back(frame.cloud[i]);
    flat_box.push_back(frame.box_of[i]);
  }
  for (const bool organized : {true, false}) {
    auto result =
        SegmentScene(organized ? frame.cloud : flat, SegmentationOptions{});
    ASSERT_TRUE(result.ok()) << result.status();
    const std::vector<int>& box_of = organized ? frame.box_of : flat_box;
    std::vector<int> found(boxes.size(), 0);
    for (const auto& o : result->objects) {
      const int b = box_of[o.indices.front()];
      if (b >= 0) ++found[b];
    }
    EXPECT_EQ(found[1], 1) << (organized ? "organized" : "voxel");
    EXPECT_EQ(found[2], 1) << (organized ? "organized" : "voxel");
  }
}

// min_cluster_points is meant for a VGA Kinect (f = 525 px). A 160 x 120
// frame (f = 131 px) sees a 4 cm box 0.8 m away in ~60 pixels; the
// organized path scales the limit by (f / 525)^2 (floor 40) and keeps it,
// the voxel path, which cannot know the camera, drops it.
TEST(SegmentSceneOrganizedTest, SmallObjectAtLowResolutionIsKept) {
  const std::vector<PinholeFrame::Box> boxes = {
      {-0.02f, 0.02f, 0.80f, 0.84f, 0.06f},
  };
  const PinholeFrame frame(160, 120, 0.30f, boxes);
  long box_pixels = 0;
  Cloud flat;
  for (size_t i = 0; i < frame.cloud.size(); ++i) {
    box_pixels += frame.box_of[i] == 0 ? 1 : 0;
    if (std::isfinite(frame.cloud[i].z)) flat.push_back(frame.cloud[i]);
  }
  ASSERT_GT(box_pixels, 40);
  ASSERT_LT(box_pixels, SegmentationOptions{}.min_cluster_points);
  auto organized = SegmentScene(frame.cloud, SegmentationOptions{});
  ASSERT_TRUE(organized.ok()) << organized.status();
  ASSERT_EQ(organized->objects.size(), 1u);
  for (int i : organized->objects[0].indices) ASSERT_EQ(frame.box_of[i], 0);
  auto voxel = SegmentScene(flat, SegmentationOptions{});
  ASSERT_TRUE(voxel.ok()) << voxel.status();
  EXPECT_TRUE(voxel->objects.empty());
  std::printf(
      "[figure] 160x120 frame: 4 cm box %ld pixels, organized "
      "cluster %zu points\n",
      box_pixels, organized->objects[0].indices.size());
}

// The hosted rule of ChooseCandidate: a table top (a slab on legs the ray
// caster does not draw, 0.45 m above the floor) seen beside much more floor,
// with one object whose lowest visible point is 6 cm above the slab (as a
// sitting teddy's is, seen steeply). Nothing touches either plane, so
// neither "supports" objects and the floor has far more points; the slab
// wins because it hosts an object's weight and the floor supports none, and
// the object is found.
TEST(SegmentSceneOrganizedTest, TopSurfaceHostingAnObjectBeatsABiggerFloor) {
  constexpr float kFloorY = 0.75f;  // below the camera
  const std::vector<PinholeFrame::Box> boxes = {
      {-0.15f, 0.15f, 0.90f, 1.30f, 0.03f, 0.42f},  // slab, top 0.45 m up
      {-0.04f, 0.04f, 1.00f, 1.08f, 0.10f, 0.51f},  // 6 cm above the slab
  };
  const PinholeFrame frame(320, 240, kFloorY, boxes);
  long floor_pixels = 0, object_pixels = 0;
  for (size_t i = 0; i < frame.cloud.size(); ++i) {
    if (!std::isfinite(frame.cloud[i].z)) continue;
    floor_pixels += frame.box_of[i] < 0 ? 1 : 0;
    object_pixels += frame.box_of[i] == 1 ? 1 : 0;
  }
  ASSERT_GT(object_pixels, SegmentationOptions{}.min_cluster_points);
  auto result = SegmentScene(frame.cloud, SegmentationOptions{});
  ASSERT_TRUE(result.ok()) << result.status();
  const Eigen::Vector4f plane = result->plane.coefficients;
  EXPECT_GT(plane.head<3>().dot(Eigen::Vector3f(0, -1, 0)), 0.999f);
  // Within the inlier band: the slab's front face rows near its top
  // count as inliers too.
  EXPECT_NEAR(plane[3], kFloorY - 0.45f,
              SegmentationOptions{}.plane_distance_threshold_m)
      << "the slab's top";
  ASSERT_EQ(result->objects.size(), 1u);
  int on_object = 0;
  for (int i : result->objects[0].indices) {
    on_object += frame.box_of[i] == 1 ? 1 : 0;
  }
  EXPECT_EQ(on_object, static_cast<int>(result->objects[0].indices.size()));
  EXPECT_GE(on_object, 0.9 * object_pixels);
  std::printf(
      "[figure] slab over floor: floor %ld pixels, object %ld pixels, "
      "cluster %zu points, slab inliers %d\n",
      floor_pixels, object_pixels, result->objects[0].indices.size(),
      result->plane.inlier_count);
}

TEST(SegmentSceneOrganizedTest, PlaneWithoutObjectsAndAllNaN) {
  const PinholeFrame empty_table(320, 240, 0.30f, {});
  auto result = SegmentScene(empty_table.cloud, SegmentationOptions{});
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_TRUE(result->objects.empty());
  PinholeFrame nan_frame(320, 240, 0.30f, kTwoBoxes);
  // Keep 100 points (< min_cluster_points) of one box.
  int kept = 0;
  for (size_t i = 0; i < nan_frame.cloud.size(); ++i) {
    if (nan_frame.box_of[i] == 0 && kept < 100) {
      ++kept;
      continue;
    }
    auto& p = nan_frame.cloud.points[i];
    p.x = p.y = p.z = kNaN;
  }
  result = SegmentScene(nan_frame.cloud, SegmentationOptions{});
  ASSERT_FALSE(result.ok());
  EXPECT_EQ(result.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(result.status().message().find("100 finite points"),
            std::string::npos)
      << result.status();
}

TEST(RecognizeSceneTest, CancelledAfterSegmentationIsDeadlineExceeded) {
  const PinholeFrame frame(320, 240, 0.30f, kTwoBoxes);
  ModelSet empty;
  PipelineOptions options;
  int polls = 0;
  options.cancelled = [&] {
    ++polls;
    return true;
  };
  auto r = RecognizeScene(frame.cloud, empty, options);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kDeadlineExceeded) << r.status();
  EXPECT_EQ(polls, 1);
}

// --- Real frames -------------------------------------------------------------

Cloud::Ptr LoadScene(const std::string& rel) {
  Cloud::Ptr cloud(new Cloud);
  if (pcl::io::loadPCDFile(testing::DataPath(rel).string(), *cloud) != 0) {
    return nullptr;
  }
  return cloud;
}

// Height range and horizontal extent (along the plane) of a cluster.
struct Extent {
  float min_h = 1e9f, max_h = -1e9f, horizontal = 0;
};
Extent ExtentOf(const Plane& plane, const Cloud& cluster) {
  Extent e;
  const Eigen::Vector3f n = plane.coefficients.head<3>();
  Eigen::Vector3f a = n.cross(Eigen::Vector3f::UnitX()).normalized();
  Eigen::Vector3f b = n.cross(a);
  float a0 = 1e9f, a1 = -1e9f, b0 = 1e9f, b1 = -1e9f;
  for (const auto& p : cluster) {
    const float h = SignedDistance(plane, p);
    e.min_h = std::min(e.min_h, h);
    e.max_h = std::max(e.max_h, h);
    const float pa = a.dot(p.getVector3fMap()), pb = b.dot(p.getVector3fMap());
    a0 = std::min(a0, pa), a1 = std::max(a1, pa);
    b0 = std::min(b0, pb), b1 = std::max(b1, pb);
  }
  e.horizontal = std::max(a1 - a0, b1 - b0);
  return e;
}

TEST(SegmentSceneDataTest, MosdTablePlaneAndObjects) {
  MUGSHOT_REQUIRE_DATA("mosd");
  std::vector<std::filesystem::path> files;
  for (const auto& entry :
       std::filesystem::directory_iterator(testing::DataPath("mosd"))) {
    const std::string name = entry.path().filename().string();
    if (name.rfind("learn", 0) == 0 && entry.path().extension() == ".pcd") {
      files.push_back(entry.path());
    }
  }
  std::sort(files.begin(), files.end());
  ASSERT_FALSE(files.empty());

  int objects = 0, covered = 0, pure = 0;
  double overlap_sum = 0;
  for (const auto& file : files) {
    pcl::PointCloud<pcl::PointXYZRGBL> labelled;
    ASSERT_EQ(pcl::io::loadPCDFile(file.string(), labelled), 0) << file;
    ASSERT_EQ(labelled.width, 640u);
    ASSERT_EQ(labelled.height, 480u);
    Cloud scene;
    pcl::copyPointCloud(labelled, scene);
    ASSERT_EQ(scene.size(), labelled.size());

    auto result = SegmentScene(scene, SegmentationOptions{});
    ASSERT_TRUE(result.ok()) << file << ": " << result.status();

    // The table: most table-labelled points lie within 1.5 cm of the plane.
    int table = 0, near = 0;
    std::map<int, std::set<int>> gt;  // object id -> input indices
    for (size_t i = 0; i < labelled.size(); ++i) {
      const auto& p = labelled[i];
      if (!std::isfinite(p.x) || !std::isfinite(p.z)) continue;
      if (p.label >= 1 && p.label <= 9) {
        ++table;
        if (std::abs(SignedDistance(result->plane, scene[i])) <= 0.015f) ++near;
      } else if (p.label >= 20) {
        gt[p.label / 10].insert(static_cast<int>(i));
      }
    }
    ASSERT_GT(table, 1000) << file;
    const double table_fraction = static_cast<double>(near) / table;
    EXPECT_GE(table_fraction, 0.9) << file;
    std::printf(
        "[figure] %s: table points within 1.5 cm of plane %.3f, "
        "%zu clusters, %zu gt objects\n",
        file.filename().c_str(), table_fraction, result->objects.size(),
        gt.size());

    for (const auto& [id, points] : gt) {
      int best_inter = 0;
      size_t best_size = 0;
      int best_cluster = -1;
      for (size_t c = 0; c < result->objects.size(); ++c) {
        int inter = 0;
        for (int i : result->objects[c].indices) inter += points.count(i);
        if (inter > best_inter) {
          best_inter = inter;
          best_size = result->objects[c].indices.size();
          best_cluster = static_cast<int>(c);
        }
      }
      const double overlap = static_cast<double>(best_inter) / points.size();
      const double purity =
          best_size ? static_cast<double>(best_inter) / best_size : 0.0;
      ++objects;
      overlap_sum += overlap;
      // "Covered": the best cluster holds >= 80% of the object and is not
      // mostly something else. A stacked box merged with the one below it
      // is covered (overlap ~1) but impure; `pure` counts the strict case.
      if (overlap >= 0.8 && purity >= 0.5) ++covered;
      if (overlap >= 0.8 && purity >= 0.8) ++pure;
      std::printf(
          "  object %d: %zu pts, cluster %d, overlap %.3f, "
          "purity %.3f\n",
          id, points.size(), best_cluster, overlap, purity);
    }
  }
  std::printf(
      "[figure] mosd: %d/%d objects covered >=80%% (mean overlap "
      "%.3f); %d/%d also >=80%% pure\n",
      covered, objects, overlap_sum / objects, pure, objects);
  EXPECT_GE(covered, static_cast<int>(std::ceil(0.8 * objects)));
}

// SegmentationOptions::threads splits the per-pixel pass into row bands and
// the per-cluster measurements of the footprint merge: on real frames the
// result must be one thread's, bit for bit.
TEST(SegmentSceneDataTest, ThreadsDoNotChangeTheResult) {
  MUGSHOT_REQUIRE_DATA("pcl-scenes/milk_cartoon_all_small_clorox.pcd");
  std::vector<Cloud::Ptr> scenes;
  scenes.push_back(LoadScene("pcl-scenes/milk_cartoon_all_small_clorox.pcd"));
  scenes.push_back(LoadScene("pcl-scenes/table_scene_mug_stereo_textured.pcd"));
  for (const char* frame : {"mosd/learn10.pcd", "mosd/learn30.pcd"}) {
    if (!std::filesystem::exists(testing::DataPath(frame))) continue;
    pcl::PointCloud<pcl::PointXYZRGBL> labelled;
    ASSERT_EQ(pcl::io::loadPCDFile(testing::DataPath(frame).string(), labelled),
              0);
    Cloud::Ptr c(new Cloud);
    pcl::copyPointCloud(labelled, *c);
    scenes.push_back(c);
  }
  int compared = 0;
  for (const Cloud::Ptr& scene : scenes) {
    ASSERT_NE(scene, nullptr);
    SegmentationOptions one;
    auto serial = SegmentScene(*scene, one);
    ASSERT_TRUE(serial.ok()) << serial.status();
    for (int threads : {2, 3, 7}) {
      SCOPED_TRACE(::testing::Message()
                   << "scene " << compared << " threads " << threads);
      SegmentationOptions many = one;
      many.threads = threads;
      auto par = SegmentScene(*scene, many);
      ASSERT_TRUE(par.ok()) << par.status();
      EXPECT_EQ(par->plane.coefficients, serial->plane.coefficients);
      EXPECT_EQ(par->plane.inlier_count, serial->plane.inlier_count);
      ASSERT_EQ(par->objects.size(), serial->objects.size());
      for (std::size_t o = 0; o < par->objects.size(); ++o) {
        EXPECT_EQ(par->objects[o].indices, serial->objects[o].indices)
            << "object " << o;
      }
    }
    ++compared;
  }
  EXPECT_GE(compared, 2);
}

// The frame shows four objects on the carpet, but only three are measurable:
// the small Clorox bottle in the lower-left corner is closer than the
// Kinect's minimum range and has (almost) no depth returns. Behind them, at
// ~1.5-1.8 m, an office chair's wheels and a cabinet foot also stand on the
// floor; they are real, small clusters, not noise.
TEST(SegmentSceneDataTest, MilkCartonSceneFloorAndObjects) {
  MUGSHOT_REQUIRE_DATA("pcl-scenes/milk_cartoon_all_small_clorox.pcd");
  Cloud::Ptr scene = LoadScene("pcl-scenes/milk_cartoon_all_small_clorox.pcd");
  ASSERT_NE(scene, nullptr);
  ASSERT_EQ(scene->width, 640u);
  ASSERT_EQ(scene->height, 480u);

  // Image boxes (u0, u1, v0, v1) of the objects, read off the RGB image.
  struct Box {
    const char* name;
    int u0, u1, v0, v1;
  };
  const Box kAll{"all detergent", 85, 200, 130, 300};
  const Box kMilk{"milk carton", 225, 335, 50, 235};
  const Box kClorox{"clorox bottle", 395, 505, 65, 265};
  const Box kSmallClorox{"small clorox", 40, 180, 400, 480};
  int small_finite = 0;
  for (int v = kSmallClorox.v0; v < kSmallClorox.v1; ++v) {
    for (int u = kSmallClorox.u0; u < kSmallClorox.u1; ++u) {
      small_finite += std::isfinite(scene->at(u, v).z) ? 1 : 0;
    }
  }
  const int small_area =
      (kSmallClorox.u1 - kSmallClorox.u0) * (kSmallClorox.v1 - kSmallClorox.v0);
  std::printf(
      "[figure] milk scene: small clorox box has %d/%d finite "
      "points (too close for the sensor)\n",
      small_finite, small_area);
  EXPECT_LT(small_finite, small_area / 10);

  auto result = SegmentScene(*scene, SegmentationOptions{});
  ASSERT_TRUE(result.ok()) << result.status();
  int finite = 0;
  for (const auto& p : *scene) finite += std::isfinite(p.z) ? 1 : 0;
  // The carpet fills most of the frame.
  EXPECT_GT(result->plane.inlier_count, finite / 2);
  std::printf(
      "[figure] milk scene: plane inliers %d of %d finite, %zu "
      "clusters:",
      result->plane.inlier_count, finite, result->objects.size());
  for (const auto& o : result->objects) {
    const Extent e = ExtentOf(result->plane, *o.cloud);
    Eigen::Vector3f mean = Eigen::Vector3f::Zero();
    for (const auto& p : *o.cloud) mean += p.getVector3fMap();
    mean /= static_cast<float>(o.cloud->size());
    std::printf(" %zu (h %.3f-%.3f m, w %.3f m, %.2f m away)", o.indices.size(),
                e.min_h, e.max_h, e.horizontal, mean.norm());
  }
  std::printf("\n");
  ASSERT_GE(result->objects.size(), 3u);

  // The three measurable objects are the three largest clusters, one each,
  // each mostly inside its image box.
  auto share_in = [&](const ObjectCluster& o, const Box& b) {
    int in = 0;
    for (int i : o.indices) {
      const int u = i % 640, v = i / 640;
      in += (u >= b.u0 && u < b.u1 && v >= b.v0 && v < b.v1) ? 1 : 0;
    }
    return static_cast<double>(in) / o.indices.size();
  };
  for (const Box& box : {kAll, kMilk, kClorox}) {
    int matches = 0;
    for (size_t c = 0; c < 3; ++c) {
      if (share_in(result->objects[c], box) > 0.95) ++matches;
    }
    EXPECT_EQ(matches, 1) << box.name;
  }
  for (size_t c = 0; c < 3; ++c) {
    const ObjectCluster& o = result->objects[c];
    EXPECT_GE(o.indices.size(), 5000u);
    const Extent e = ExtentOf(result->plane, *o.cloud);
    // Bottles and a carton, 20-30 cm tall, standing on the floor.
    EXPECT_LT(e.min_h, 0.02f);
    EXPECT_GT(e.max_h, 0.18f);
    EXPECT_LT(e.max_h, 0.32f);
    EXPECT_LT(e.horizontal, 0.25f);
  }
  // The Clorox bottle's handle, cut off from the body by a depth shadow, is
  // part of the bottle's cluster.
  const Box kHandle{"clorox handle", 462, 500, 90, 150};
  int handle_points = 0;
  for (size_t c = 0; c < 3; ++c) {
    if (share_in(result->objects[c], kClorox) <= 0.95) continue;
    for (int i : result->objects[c].indices) {
      const int u = i % 640, v = i / 640;
      handle_points += (u >= kHandle.u0 && u < kHandle.u1 && v >= kHandle.v0 &&
                        v < kHandle.v1)
                           ? 1
                           : 0;
    }
  }
  EXPECT_GE(handle_points, 500);
  // Everything else is small and at the far side of the room.
  for (size_t c = 3; c < result->objects.size(); ++c) {
    const ObjectCluster& o = result->objects[c];
    EXPECT_LT(o.indices.size(), 1500u);
    Eigen::Vector3f mean = Eigen::Vector3f::Zero();
    for (const auto& p : *o.cloud) mean += p.getVector3fMap();
    mean /= static_cast<float>(o.cloud->size());
    EXPECT_GT(mean.norm(), 1.3f);
  }
}

TEST(SegmentSceneDataTest, MugOnTableIsTheLargestCluster) {
  MUGSHOT_REQUIRE_DATA("pcl-scenes/table_scene_mug_stereo_textured.pcd");
  Cloud::Ptr scene =
      LoadScene("pcl-scenes/table_scene_mug_stereo_textured.pcd");
  ASSERT_NE(scene, nullptr);
  auto result = SegmentScene(*scene, SegmentationOptions{});
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_GT(result->plane.inlier_count, 10000);
  ASSERT_GE(result->objects.size(), 1u);
  std::printf("[figure] mug scene: plane inliers %d, %zu clusters:",
              result->plane.inlier_count, result->objects.size());
  for (const auto& o : result->objects) {
    const Extent e = ExtentOf(result->plane, *o.cloud);
    std::printf(" %zu (h %.3f-%.3f m, w %.3f m)", o.indices.size(), e.min_h,
                e.max_h, e.horizontal);
  }
  std::printf("\n");
  // A mug: stands on the table, ~8-15 cm tall, ~8-15 cm across (handle
  // included).
  const Extent mug = ExtentOf(result->plane, *result->objects[0].cloud);
  EXPECT_LT(mug.min_h, 0.025f);
  EXPECT_GT(mug.max_h, 0.07f);
  EXPECT_LT(mug.max_h, 0.15f);
  EXPECT_GT(mug.horizontal, 0.06f);
  EXPECT_LT(mug.horizontal, 0.16f);
  if (result->objects.size() > 1) {
    // Whatever else is found is much smaller than the mug.
    EXPECT_LT(result->objects[1].indices.size() * 3,
              result->objects[0].indices.size());
  }
}

}  // namespace
}  // namespace mugshot
