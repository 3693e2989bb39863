// Tests of the convex hull (internal header core/src/planar.h). The hull
// drops points that cannot be vertices before sorting (SortForChain in
// planar.cc); it must return exactly what a plain monotone chain over every
// point returns.
#include "planar.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <vector>

namespace mugshot::internal {
namespace {

using Vec2 = Eigen::Vector2d;
using Points = std::vector<Vec2>;

double Cross(const Vec2& o, const Vec2& a, const Vec2& b) {
  return (a.x() - o.x()) * (b.y() - o.y()) - (a.y() - o.y()) * (b.x() - o.x());
}

// Andrew's monotone chain over every point, no prefilter: the reference.
Points PlainHull(Points pts) {
  std::sort(pts.begin(), pts.end(), [](const Vec2& a, const Vec2& b) {
    return a.x() < b.x() || (a.x() == b.x() && a.y() < b.y());
  });
  pts.erase(std::unique(pts.begin(), pts.end()), pts.end());
  if (pts.size() < 3) return pts;
  Points hull(2 * pts.size());
  std::size_t k = 0;
  for (const Vec2& p : pts) {
    while (k >= 2 && Cross(hull[k - 2], hull[k - 1], p) <= 0.0) --k;
    hull[k++] = p;
  }
  for (std::size_t i = pts.size() - 1, lower = k + 1; i-- > 0;) {
    while (k >= lower && Cross(hull[k - 2], hull[k - 1], pts[i]) <= 0.0) --k;
    hull[k++] = pts[i];
  }
  hull.resize(k - 1);
  return hull;
}

Points Rotated(Points pts, double angle) {
  const Eigen::Rotation2Dd r(angle);
  for (Vec2& p : pts) p = r * p;
  return pts;
}

TEST(ConvexHullTest, EqualsThePlainChainOnFilledShapes) {
  std::mt19937 rng(20261217);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::normal_distribution<double> g(0.0, 1.0);
  for (const int n : {255, 256, 1000, 20000, 120000}) {
    Points square, disc, gauss, sliver, table;
    for (int i = 0; i < n; ++i) {
      square.emplace_back(u(rng), u(rng));
      Vec2 d(u(rng), u(rng));
      while (d.squaredNorm() > 1.0) d = Vec2(u(rng), u(rng));
      disc.push_back(d);
      gauss.emplace_back(g(rng), g(rng));
      sliver.emplace_back(u(rng) * 3.0, u(rng) * 1e-3);  // 3000:1
      // A table top in plane coordinates: a metre-sized rectangle with a
      // bite taken out where an object hid it, metres from the origin.
      Vec2 t(1.2 * u(rng), 0.4 * u(rng));
      if (t.x() > 0.8 && t.y() > 0.2) t.y() -= 0.3;
      table.push_back(t + Vec2(3.0, -2.0));
    }
    for (double angle : {0.0, 0.3, M_PI / 4, 1.2}) {
      for (const Points* shape : {&square, &disc, &gauss, &sliver, &table}) {
        const Points pts = Rotated(*shape, angle);
        const Points want = PlainHull(pts);
        ASSERT_GE(want.size(), 3u);
        EXPECT_EQ(ConvexHull(pts), want) << "n=" << n << " angle=" << angle
                                         << " shape " << (shape - &square);
      }
    }
  }
}

TEST(ConvexHullTest, EqualsThePlainChainOnGridsDuplicatesAndEdgePoints) {
  // Integer grids put many points on the hull's edges and on bucket
  // boundaries; duplicates and collinear points must not change the
  // vertices either.
  Points grid;
  for (int x = 0; x <= 200; ++x) {
    for (int y = 0; y <= 100; ++y) {
      grid.emplace_back(x * 0.005, y * 0.005);
      if ((x + y) % 7 == 0) grid.emplace_back(x * 0.005, y * 0.005);
    }
  }
  EXPECT_EQ(ConvexHull(grid), PlainHull(grid));
  EXPECT_EQ(ConvexHull(grid).size(), 4u);  // the corners only
  const Points diamond = Rotated(grid, M_PI / 4);
  EXPECT_EQ(ConvexHull(diamond), PlainHull(diamond));

  // Points on a circle: every one is a vertex, none may be dropped.
  Points circle;
  for (int i = 0; i < 5000; ++i) {
    const double a = 2.0 * M_PI * i / 5000.0;
    circle.emplace_back(std::cos(a), std::sin(a));
  }
  EXPECT_EQ(ConvexHull(circle), PlainHull(circle));
  EXPECT_EQ(ConvexHull(circle).size(), PlainHull(circle).size());
  EXPECT_GT(ConvexHull(circle).size(), 4000u);

  // Collinear along an axis (zero-height box) and all equal.
  Points line, same(1000, Vec2(0.5, -0.5));
  for (int i = 0; i < 1000; ++i) line.emplace_back(i * 0.001, 2.0);
  EXPECT_EQ(ConvexHull(line), PlainHull(line));
  EXPECT_EQ(ConvexHull(line).size(), 2u);
  EXPECT_EQ(ConvexHull(same).size(), 1u);
  EXPECT_TRUE(ConvexHull({}).empty());
}

TEST(ConvexHullTest, NonFinitePointsAreIgnored) {
  // The hull of the finite points, whatever the bucketing does with the
  // others (a NaN compares false with everything and would break the sort).
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Points finite;
  for (int i = 0; i < 2000; ++i) finite.emplace_back(u(rng), u(rng));
  Points pts = finite;
  const double inf = std::numeric_limits<double>::infinity();
  pts.insert(pts.begin() + 1000, Vec2(std::nan(""), 0.0));
  pts.insert(pts.begin() + 10, Vec2(0.0, std::nan("")));
  pts.insert(pts.begin() + 500, Vec2(inf, 0.0));
  pts.push_back(Vec2(-inf, inf));
  const Points hull = ConvexHull(pts);
  EXPECT_EQ(hull, ConvexHull(finite));
  EXPECT_GE(hull.size(), 3u);
  for (const Vec2& p : hull) EXPECT_TRUE(p.allFinite());
  EXPECT_TRUE(ConvexHull({Vec2(std::nan(""), 1.0)}).empty());
}

}  // namespace
}  // namespace mugshot::internal
