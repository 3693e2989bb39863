#include "planar.h"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>

namespace mugshot {
namespace internal {
namespace {

using Vec2 = Eigen::Vector2d;

double Cross(const Vec2& o, const Vec2& a, const Vec2& b) {
  return (a.x() - o.x()) * (b.y() - o.y()) - (a.y() - o.y()) * (b.x() - o.x());
}

}  // namespace

std::vector<Vec2> ConvexHull(std::vector<Vec2> pts) {
  // Akl-Toussaint: points strictly inside the quadrilateral of the four
  // axis-extreme points cannot be hull vertices. Dropping them first leaves
  // the same hull but sorts a few percent of the points: the sort was ~10 %
  // of a frame's instructions (cluster and plane hulls of 10^4-10^5 points).
  if (pts.size() > 64) {
    std::size_t e[4] = {0, 0, 0, 0};  // min x, min y, max x, max y
    for (std::size_t i = 1; i < pts.size(); ++i) {
      if (pts[i].x() < pts[e[0]].x()) e[0] = i;
      if (pts[i].y() < pts[e[1]].y()) e[1] = i;
      if (pts[i].x() > pts[e[2]].x()) e[2] = i;
      if (pts[i].y() > pts[e[3]].y()) e[3] = i;
    }
    const Vec2 quad[4] = {pts[e[0]], pts[e[1]], pts[e[2]], pts[e[3]]};
    auto strictly_inside = [&](const Vec2& p) {
      for (int j = 0; j < 4; ++j) {
        // Counter-clockwise quad; a zero-length edge keeps every point.
        if (!(Cross(quad[j], quad[(j + 1) % 4], p) > 0.0)) return false;
      }
      return true;
    };
    pts.erase(std::remove_if(pts.begin(), pts.end(), strictly_inside),
              pts.end());
  }
  std::sort(pts.begin(), pts.end(), [](const Vec2& a, const Vec2& b) {
    return a.x() < b.x() || (a.x() == b.x() && a.y() < b.y());
  });
  pts.erase(std::unique(pts.begin(), pts.end()), pts.end());
  if (pts.size() < 3) return pts;
  std::vector<Vec2> hull(2 * pts.size());
  std::size_t k = 0;
  for (const auto& p : pts) {  // lower hull
    while (k >= 2 && Cross(hull[k - 2], hull[k - 1], p) <= 0.0) --k;
    hull[k++] = p;
  }
  for (std::size_t i = pts.size() - 1, lower = k + 1; i-- > 0;) {  // upper
    while (k >= lower && Cross(hull[k - 2], hull[k - 1], pts[i]) <= 0.0) --k;
    hull[k++] = pts[i];
  }
  hull.resize(k - 1);  // the last point repeats the first
  return hull;
}

Rect2D MinAreaRect(const std::vector<Vec2>& hull) {
  Rect2D best;
  if (hull.empty()) return best;
  if (hull.size() == 1) {
    best.center = hull[0];
    return best;
  }
  double best_area = std::numeric_limits<double>::infinity();
  double best_along = 0.0;
  Vec2 major_dir = Vec2::UnitX();
  for (std::size_t i = 0; i < hull.size(); ++i) {
    const Vec2 edge = hull[(i + 1) % hull.size()] - hull[i];
    const double len = edge.norm();
    if (len <= 0.0) continue;
    const Vec2 u = edge / len;
    const Vec2 v(-u.y(), u.x());
    double umin = std::numeric_limits<double>::infinity(), umax = -umin;
    double vmin = umin, vmax = -umin;
    for (const auto& p : hull) {
      const double a = p.dot(u), b = p.dot(v);
      umin = std::min(umin, a);
      umax = std::max(umax, a);
      vmin = std::min(vmin, b);
      vmax = std::max(vmax, b);
    }
    const double along = umax - umin, across = vmax - vmin;
    const double area = along * across;
    // Ties (a collinear hull has area 0 for every edge) keep the longest
    // extent so that a segment reports its length.
    if (area < best_area || (area == best_area && along > best_along)) {
      best_area = area;
      best_along = along;
      best.center = u * (0.5 * (umin + umax)) + v * (0.5 * (vmin + vmax));
      best.major = std::max(along, across);
      best.minor = std::min(along, across);
      major_dir = along >= across ? u : v;
    }
  }
  double yaw = std::atan2(major_dir.y(), major_dir.x());
  if (yaw <= -M_PI / 2) yaw += M_PI;
  if (yaw > M_PI / 2) yaw -= M_PI;
  best.yaw_rad = yaw;
  return best;
}

}  // namespace internal
}  // namespace mugshot
