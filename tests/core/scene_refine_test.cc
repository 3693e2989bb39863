// Tests of the scene-independent segmentation refinements (internal header
// core/src/scene_refine.h): the plane's depth-noise model and the merging
// of clusters that share a footprint.
#include "scene_refine.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace mugshot::internal {
namespace {

using Poly = std::vector<Eigen::Vector2d>;

Poly Square(double x0, double y0, double side) {
  return {{x0, y0}, {x0 + side, y0}, {x0 + side, y0 + side}, {x0, y0 + side}};
}

TEST(ConvexIntersectionTest, OverlapDisjointAndContained) {
  EXPECT_NEAR(ConvexIntersectionArea(Square(0, 0, 1), Square(0.5, 0, 1)), 0.5,
              1e-12);
  EXPECT_NEAR(ConvexIntersectionArea(Square(0, 0, 1), Square(2, 2, 1)), 0.0,
              1e-12);
  EXPECT_NEAR(ConvexIntersectionArea(Square(0, 0, 1), Square(0.25, 0.25, 0.5)),
              0.25, 1e-12);
  EXPECT_EQ(ConvexIntersectionArea(Square(0, 0, 1), {{0, 0}, {1, 1}}), 0.0);
  EXPECT_NEAR(PolygonArea(Square(3, 4, 2)), 4.0, 1e-12);
}

TEST(ConvexDistanceTest, GapTouchOverlapAndDegenerate) {
  EXPECT_NEAR(ConvexDistance(Square(0, 0, 1), Square(1.5, 0, 1)), 0.5, 1e-12);
  // Diagonal gap: corner (1, 1) to corner (2, 2).
  EXPECT_NEAR(ConvexDistance(Square(0, 0, 1), Square(2, 2, 1)), std::sqrt(2.0),
              1e-12);
  EXPECT_EQ(ConvexDistance(Square(0, 0, 1), Square(1, 0, 1)), 0.0);  // touch
  EXPECT_EQ(ConvexDistance(Square(0, 0, 1), Square(0.2, 0.2, 0.5)), 0.0);
  EXPECT_EQ(ConvexDistance(Square(0.2, 0.2, 0.5), Square(0, 0, 1)), 0.0);
  // A plus sign: no vertex of either lies inside the other.
  const Poly wide = {{-2, -0.1}, {2, -0.1}, {2, 0.1}, {-2, 0.1}};
  const Poly tall = {{-0.1, -2}, {0.1, -2}, {0.1, 2}, {-0.1, 2}};
  EXPECT_EQ(ConvexDistance(wide, tall), 0.0);
  // A point and a segment.
  EXPECT_NEAR(ConvexDistance({{3, 0.5}}, Square(0, 0, 1)), 2.0, 1e-12);
  EXPECT_NEAR(ConvexDistance({{0, 2}, {1, 2}}, Square(0, 0, 1)), 1.0, 1e-12);
  EXPECT_TRUE(std::isinf(ConvexDistance({}, Square(0, 0, 1))));
}

TEST(SelectTablePatchesTest, JoinsNearPatchesOnlyAndChains) {
  // 0: the heaviest; 1: 0.1 m to its right; 2: 0.1 m beyond 1 (0.9 m from
  // 0's hull, reached through 1); 3: 2 m away; 4: near but a speck.
  const std::vector<Poly> hulls = {Square(0, 0, 1), Square(1.1, 0, 0.5),
                                   Square(1.7, 0, 0.5), Square(4, 0, 1),
                                   Square(0, 1.05, 0.1)};
  const std::vector<long> weights = {1000, 200, 100, 900, 10};
  const std::vector<size_t> chosen =
      SelectTablePatches(hulls, weights, 0.05, 0.25);
  EXPECT_EQ(chosen, (std::vector<size_t>{0, 1, 2}));
  // A gap of 0.1 m does not join at max_gap 0.05.
  EXPECT_EQ(SelectTablePatches(hulls, weights, 0.05, 0.05),
            (std::vector<size_t>{0}));
  // The speck joins when min_share allows it.
  const std::vector<size_t> all = SelectTablePatches(hulls, weights, 0.0, 0.25);
  EXPECT_EQ(all.size(), 4u);
  EXPECT_TRUE(SelectTablePatches({}, {}, 0.05, 0.25).empty());
}

// A horizontal table seen by a camera above it: plane y = 0.7 in camera
// coordinates: points at ranges 0.6 to 1.6 m get Gaussian axial noise
// sigma(r) = 1 mm + 3 mm * r^2, of which the plane sees the normal share.
Cloud NoisyTable(int n, double contamination, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> range(0.6f, 1.6f);
  std::uniform_real_distribution<float> across(-0.3f, 0.3f);
  std::uniform_real_distribution<float> unit(0.0f, 1.0f);
  std::normal_distribution<float> gauss(0.0f, 1.0f);
  // Plane through (0, 0.5, 0) with normal (0, -1, 0): d = n.p + 0.5 > 0 at
  // the origin, so "above" is towards the camera (y < 0.5).
  Cloud c;
  for (int i = 0; i < n; ++i) {
    const float r = range(rng);
    const float x = across(rng);
    const float z = std::sqrt(std::max(0.01f, r * r - x * x - 0.25f));
    // Axial (along-ray) noise seen along the plane normal: times the
    // cosine between ray and normal, 0.5 / r here.
    float offset = (0.001f + 0.003f * r * r) * (0.5f / r) * gauss(rng);
    if (unit(rng) < contamination) offset = 0.005f + 0.03f * unit(rng);
    Point p;
    p.x = x;
    p.y = 0.5f - offset;
    p.z = z;
    c.push_back(p);
  }
  Point nan;
  nan.x = nan.y = nan.z = std::numeric_limits<float>::quiet_NaN();
  c.push_back(nan);
  return c;
}

const Eigen::Vector4f kPlane(0.0f, -1.0f, 0.0f, 0.5f);

TEST(FitPlaneNoiseTest, RecoversRangeDependentSigma) {
  const Cloud c = NoisyTable(60000, 0.0, 11);
  const DepthNoise m = FitPlaneNoise(c, kPlane, 0.04f, 3.0f, 1);
  ASSERT_GT(m.samples, 50000);
  for (float r : {0.7f, 1.0f, 1.5f}) {
    const float truth = 0.001f + 0.003f * r * r;
    EXPECT_NEAR(m.Sigma(r), truth, 0.12f * truth) << "range " << r;
  }
}

TEST(FitPlaneNoiseTest, RobustToObjectBasesInTheBand) {
  // 15 % of the points are object surfaces 5-35 mm above the plane.
  const Cloud c = NoisyTable(60000, 0.15, 12);
  const DepthNoise m = FitPlaneNoise(c, kPlane, 0.04f, 3.0f, 2);
  for (float r : {0.7f, 1.0f, 1.5f}) {
    const float truth = 0.001f + 0.003f * r * r;
    EXPECT_NEAR(m.Sigma(r), truth, 0.3f * truth) << "range " << r;
  }
}

TEST(FitPlaneNoiseTest, TooFewSamplesGivesNoModel) {
  const Cloud c = NoisyTable(300, 0.0, 13);
  const DepthNoise m = FitPlaneNoise(c, kPlane, 0.04f, 3.0f, 1);
  EXPECT_EQ(m.samples, 0);
  EXPECT_EQ(m.Sigma(1.0f), 0.0f);
  EXPECT_EQ(FitPlaneNoise(Cloud(), kPlane, 0.04f, 3.0f, 1).samples, 0);
}

// A cylinder-ish cluster of points standing on the plane y = 0.5 (camera
// frame, as above) around (cx, cz), radius rad, heights [h0, h1].
ObjectCluster Blob(float cx, float cz, float rad, float h0, float h1,
                   int first_index, int n, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> unit(0.0f, 1.0f);
  ObjectCluster o;
  o.cloud.reset(new Cloud);
  for (int i = 0; i < n; ++i) {
    const float a = 6.2831853f * unit(rng);
    const float rr = rad * std::sqrt(unit(rng));
    Point p;
    p.x = cx + rr * std::cos(a);
    p.z = cz + rr * std::sin(a);
    p.y = 0.5f - (h0 + (h1 - h0) * unit(rng));
    o.cloud->push_back(p);
    o.indices.push_back(first_index + 2 * i);  // interleaved with others
  }
  return o;
}

TEST(MergeFootprintOverlapsTest, MergesPartsOfOneFootprintOnly) {
  std::vector<ObjectCluster> in;
  in.push_back(Blob(0.0f, 1.0f, 0.04f, 0.01f, 0.10f, 0, 300, 1));      // front
  in.push_back(Blob(0.01f, 1.01f, 0.035f, 0.06f, 0.10f, 1, 200, 2));   // rim
  in.push_back(Blob(0.20f, 1.0f, 0.04f, 0.01f, 0.10f, 5000, 250, 3));  // apart
  const std::vector<ObjectCluster> out =
      MergeFootprintOverlaps(in, kPlane, 0.5f);
  ASSERT_EQ(out.size(), 2u);
  EXPECT_EQ(out[0].indices.size(), 500u);
  EXPECT_EQ(out[0].cloud->size(), 500u);
  EXPECT_TRUE(std::is_sorted(out[0].indices.begin(), out[0].indices.end()));
  EXPECT_EQ(out[1].indices.size(), 250u);
  EXPECT_EQ(out[1].indices.front(), 5000);
  // Points follow their indices: index 1 is the rim's first point.
  EXPECT_EQ(out[0].indices[1], 1);
  EXPECT_FLOAT_EQ(out[0].cloud->points[1].x, in[1].cloud->points[0].x);
}

TEST(MergeFootprintOverlapsTest, TouchingNeighboursStaySeparate) {
  std::vector<ObjectCluster> in;
  in.push_back(Blob(0.0f, 1.0f, 0.04f, 0.01f, 0.10f, 0, 300, 4));
  // Centres 7.5 cm apart, radii 4 cm: the discs overlap by a 5 mm sliver.
  in.push_back(Blob(0.075f, 1.0f, 0.04f, 0.01f, 0.10f, 1, 300, 5));
  EXPECT_EQ(MergeFootprintOverlaps(in, kPlane, 0.5f).size(), 2u);
  EXPECT_TRUE(MergeFootprintOverlaps({}, kPlane, 0.5f).empty());
}

// An arc of a vertical cylinder wall around (cx, cz) seen from the origin:
// the front half (facing the sensor, convex) or the back half (its inside,
// concave), heights [h0, h1] above the plane y = 0.5.
// half_angle: how far around the wall it reaches each way (radians).
ObjectCluster Arc(float cx, float cz, float rad, bool back, float h0, float h1,
                  int first_index, int n, uint32_t seed,
                  float half_angle = 1.22f) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> unit(0.0f, 1.0f);
  ObjectCluster o;
  o.cloud.reset(new Cloud);
  for (int i = 0; i < n; ++i) {
    // Angles of +-half_angle (default 70 degrees) around the direction
    // towards (back) or away from (front) the sensor: grazing-angle
    // dropout takes the rest.
    const float a =
        (unit(rng) - 0.5f) * 2.0f * half_angle + (back ? 1.5708f : -1.5708f);
    Point p;
    p.x = cx + rad * std::cos(a);
    p.z = cz + rad * std::sin(a);
    p.y = 0.5f - (h0 + (h1 - h0) * unit(rng));
    o.cloud->push_back(p);
    o.indices.push_back(first_index + i);
  }
  return o;
}

TEST(ConcavityTest, InsideOfAWallIsHollowFrontIsNot) {
  const Eigen::Vector3f n(0, -1, 0);
  EXPECT_GT(ConcavityTowardSensor(
                *Arc(0, 1, 0.04f, true, 0.01f, 0.09f, 0, 300, 1).cloud, n),
            0.1);
  EXPECT_LT(ConcavityTowardSensor(
                *Arc(0, 1, 0.04f, false, 0.01f, 0.09f, 0, 300, 2).cloud, n),
            -0.1);
  EXPECT_EQ(ConcavityTowardSensor(Cloud(), n), 0.0);
}

// A mug seen from above: its outer front wall and the inside of its back
// wall, 4 cm radius, footprints apart (no overlap at all).
TEST(MergeFootprintOverlapsTest, HalvesOfOneMugMergeOnlyWithTheRule) {
  HalvesRule rule;
  rule.touch_gap_m = 0.015f;
  std::vector<ObjectCluster> in;
  in.push_back(Arc(0, 1, 0.04f, false, 0.005f, 0.10f, 0, 300, 3));
  in.push_back(Arc(0, 1, 0.036f, true, 0.03f, 0.10f, 1000, 200, 4));
  EXPECT_EQ(MergeFootprintOverlaps(in, kPlane, 0.5f).size(), 2u);
  const auto out = MergeFootprintOverlaps(in, kPlane, 0.5f, rule);
  ASSERT_EQ(out.size(), 1u);
  EXPECT_EQ(out[0].indices.size(), 500u);
}

// The handle stands out sideways from the back half: across the line of
// sight the far piece then reaches past the front wall's end on one side.
TEST(MergeFootprintOverlapsTest, HalvesMergeWithTheHandleOnTheBackHalf) {
  HalvesRule rule;
  rule.touch_gap_m = 0.015f;
  std::vector<ObjectCluster> in;
  in.push_back(Arc(0, 1, 0.04f, false, 0.005f, 0.10f, 0, 300, 11));
  ObjectCluster back = Arc(0, 1, 0.036f, true, 0.03f, 0.10f, 1000, 200, 12);
  // A handle: 60 points 4-6.5 cm to the side, at mid height, behind the
  // centre.
  std::mt19937 rng(13);
  std::uniform_real_distribution<float> unit(0.0f, 1.0f);
  for (int i = 0; i < 60; ++i) {
    Point p;
    p.x = 0.04f + 0.025f * unit(rng);
    p.z = 1.0f + 0.01f * unit(rng);
    p.y = 0.5f - (0.04f + 0.04f * unit(rng));
    back.cloud->push_back(p);
    back.indices.push_back(2000 + i);
  }
  in.push_back(std::move(back));
  const auto out = MergeFootprintOverlaps(in, kPlane, 0.5f, rule);
  ASSERT_EQ(out.size(), 1u);
  EXPECT_EQ(out[0].indices.size(), 560u);
}

// From steeply above a noisy sensor both walls keep only +-55 degrees of
// the circle: 4.4 cm apart on the plane, more than the gap rule allows
// (0.6 x the shorter's 5.9 cm), but across the line of sight the inside's
// 5.9 cm lie within the front wall's 6.5 cm and together they are 7.6 cm
// deep: one object's silhouette.
TEST(MergeFootprintOverlapsTest, HalvesWithCoincidentSilhouettesMerge) {
  HalvesRule rule;
  rule.touch_gap_m = 0.015f;
  std::vector<ObjectCluster> in;
  in.push_back(Arc(0, 1, 0.04f, false, 0.005f, 0.10f, 0, 300, 23, 0.96f));
  in.push_back(Arc(0, 1, 0.036f, true, 0.03f, 0.10f, 1000, 200, 24, 0.96f));
  auto out = MergeFootprintOverlaps(in, kPlane, 0.5f, rule);
  ASSERT_EQ(out.size(), 1u);
  EXPECT_EQ(out[0].indices.size(), 500u);
  // The gap rule alone keeps them apart: the silhouettes are what merges.
  rule.max_depth_ratio = 0.0f;
  EXPECT_EQ(MergeFootprintOverlaps(in, kPlane, 0.5f, rule).size(), 2u);
}

// The same two walls a mug apart along the line of sight (a second mug's
// inside behind the first one's front wall): as wide, but 2.5 x as deep
// and 13 cm apart.
TEST(MergeFootprintOverlapsTest, InsideOfAMugBehindAnotherStaysSeparate) {
  HalvesRule rule;
  rule.touch_gap_m = 0.015f;
  std::vector<ObjectCluster> in;
  in.push_back(Arc(0, 1, 0.04f, false, 0.005f, 0.10f, 0, 300, 25, 0.96f));
  in.push_back(Arc(0, 1.09f, 0.036f, true, 0.03f, 0.10f, 1000, 200, 26, 0.96f));
  EXPECT_EQ(MergeFootprintOverlaps(in, kPlane, 0.5f, rule).size(), 2u);
  // Even with a generous gap allowance the depth keeps them apart.
  rule.max_gap_ratio = 10.0f;
  EXPECT_EQ(MergeFootprintOverlaps(in, kPlane, 0.5f, rule).size(), 2u);
}

// The front wall of a can (3 cm radius, 12 cm tall) 6.4 cm before the
// inside of a bowl's back wall (7.5 cm radius, 9 cm): across the line of
// sight the can lies within the bowl, the gap is under 0.75 x the bowl's
// width and the union not twice as deep, but the can is 0.46 x as wide
// and its top 25 % higher: two objects. (The old gap rule, 0.6 x the can's
// 5.6 cm, would not merge them either.)
TEST(MergeFootprintOverlapsTest, ACanBeforeTheInsideOfABowlStaysSeparate) {
  HalvesRule rule;
  rule.touch_gap_m = 0.015f;
  std::vector<ObjectCluster> in;
  in.push_back(Arc(0, 0.99f, 0.03f, false, 0.005f, 0.12f, 0, 300, 27));
  in.push_back(Arc(0, 1.0f, 0.075f, true, 0.01f, 0.09f, 1000, 400, 28, 0.96f));
  EXPECT_EQ(MergeFootprintOverlaps(in, kPlane, 0.5f, rule).size(), 2u);
  // Without the width and top tests the silhouettes would merge them.
  rule.min_silhouette_width_ratio = 0.0f;
  rule.silhouette_top_share = 1.0f;
  EXPECT_EQ(MergeFootprintOverlaps(in, kPlane, 0.5f, rule).size(), 1u);
}

// A box's flat front before the inside of a mug is not a mug's outer wall.
TEST(MergeFootprintOverlapsTest, AFlatFrontBeforeAHollowStaysSeparate) {
  HalvesRule rule;
  rule.touch_gap_m = 0.015f;
  std::vector<ObjectCluster> in;
  ObjectCluster flat;
  flat.cloud.reset(new Cloud);
  std::mt19937 rng(14);
  std::uniform_real_distribution<float> unit(0.0f, 1.0f);
  for (int i = 0; i < 300; ++i) {
    Point p;
    p.x = -0.035f + 0.07f * unit(rng);
    p.z = 0.955f;
    p.y = 0.5f - (0.005f + 0.095f * unit(rng));
    flat.cloud->push_back(p);
    flat.indices.push_back(i);
  }
  EXPECT_GT(ConcavityTowardSensor(*flat.cloud, Eigen::Vector3f(0, -1, 0)),
            -0.005);
  in.push_back(std::move(flat));
  in.push_back(Arc(0, 1, 0.036f, true, 0.03f, 0.10f, 1000, 200, 15));
  EXPECT_EQ(MergeFootprintOverlaps(in, kPlane, 0.5f, rule).size(), 2u);
}

// Fragments (pieces below the size limit) only count through a merge: a
// half that completes a full cluster joins it, two halves that make an
// object of full size together are kept, anything else is dropped.
TEST(MergeFootprintOverlapsTest, FragmentsCountOnlyThroughAMerge) {
  HalvesRule rule;
  rule.touch_gap_m = 0.015f;
  Fragments f;
  f.first = 1;
  f.min_group_points = 150;
  // A full front wall and a back-half fragment: merged.
  std::vector<ObjectCluster> joined;
  joined.push_back(Arc(0, 1, 0.04f, false, 0.005f, 0.10f, 0, 300, 16));
  joined.push_back(Arc(0, 1, 0.036f, true, 0.03f, 0.10f, 1000, 100, 17));
  auto out = MergeFootprintOverlaps(joined, kPlane, 0.5f, rule, f);
  ASSERT_EQ(out.size(), 1u);
  EXPECT_EQ(out[0].indices.size(), 400u);
  // A lone fragment beside a full cluster: dropped, the cluster stays.
  std::vector<ObjectCluster> lone;
  lone.push_back(Arc(0, 1, 0.04f, false, 0.005f, 0.10f, 0, 300, 18));
  lone.push_back(Blob(0.3f, 1.0f, 0.02f, 0.01f, 0.05f, 1000, 100, 19));
  out = MergeFootprintOverlaps(lone, kPlane, 0.5f, rule, f);
  ASSERT_EQ(out.size(), 1u);
  EXPECT_EQ(out[0].indices.size(), 300u);
  // Two halves below the limit each (and a full cluster far away): kept
  // together when they reach min_group_points, dropped when not.
  for (const int half : {100, 60}) {
    std::vector<ObjectCluster> two;
    two.push_back(Blob(0.4f, 1.0f, 0.04f, 0.01f, 0.10f, 0, 300, 20));
    two.push_back(Arc(0, 1, 0.04f, false, 0.005f, 0.10f, 1000, half, 21));
    two.push_back(Arc(0, 1, 0.036f, true, 0.03f, 0.10f, 2000, half, 22));
    out = MergeFootprintOverlaps(two, kPlane, 0.5f, rule, f);
    if (2 * half >= 150) {
      ASSERT_EQ(out.size(), 2u) << half;
      EXPECT_EQ(out[1].indices.size(), static_cast<size_t>(2 * half));
    } else {
      ASSERT_EQ(out.size(), 1u) << half;
    }
    EXPECT_EQ(out[0].indices.size(), 300u);
  }
  // Without fragments nothing is dropped.
  EXPECT_EQ(MergeFootprintOverlaps(lone, kPlane, 0.5f, rule).size(), 2u);
}

TEST(MergeFootprintOverlapsTest, SecondMugBehindOrBesideStaysSeparate) {
  HalvesRule rule;
  rule.touch_gap_m = 0.015f;
  // Behind: both front walls (convex), 2 cm between the footprints.
  std::vector<ObjectCluster> behind;
  behind.push_back(Arc(0, 1, 0.04f, false, 0.005f, 0.10f, 0, 300, 5));
  behind.push_back(Arc(0, 1.10f, 0.04f, false, 0.005f, 0.10f, 1000, 300, 6));
  EXPECT_EQ(MergeFootprintOverlaps(behind, kPlane, 0.5f, rule).size(), 2u);
  // Beside, and the inside of its back wall visible: the union is twice as
  // long as either part.
  std::vector<ObjectCluster> beside;
  beside.push_back(Arc(0, 1, 0.04f, false, 0.005f, 0.10f, 0, 300, 7));
  beside.push_back(Arc(0.09f, 1, 0.036f, true, 0.03f, 0.10f, 1000, 200, 8));
  EXPECT_EQ(MergeFootprintOverlaps(beside, kPlane, 0.5f, rule).size(), 2u);
  // A short object against the inside of a tall one: tops differ.
  std::vector<ObjectCluster> short_one;
  short_one.push_back(Arc(0, 1, 0.04f, false, 0.005f, 0.04f, 0, 300, 9));
  short_one.push_back(Arc(0, 1, 0.036f, true, 0.03f, 0.10f, 1000, 200, 10));
  EXPECT_EQ(MergeFootprintOverlaps(short_one, kPlane, 0.5f, rule).size(), 2u);
}

}  // namespace
}  // namespace mugshot::internal
