#include "planar.h"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>

namespace mugshot {
namespace internal {
namespace {

using Vec2 = Eigen::Vector2d;

double Cross(const Vec2& o, const Vec2& a, const Vec2& b) {
  return (a.x() - o.x()) * (b.y() - o.y()) - (a.y() - o.y()) * (b.x() - o.x());
}

// A type, not a function: std::sort inlines a functor's call, not a
// function pointer's.
struct LessXY {
  bool operator()(const Vec2& a, const Vec2& b) const {
    return a.x() < b.x() || (a.x() == b.x() && a.y() < b.y());
  }
};

// Sorts the points by x, then y, as the monotone chain wants them, after
// dropping points that cannot be hull vertices, exactly. Cut the box of the
// points into C columns of width wx (and C rows of height wy). Let v be a
// vertex with outward normal n, n . q < n . v for every other point q. If
// |n_y| >= |n_x| and n_y > 0, a point q of v's column (|q.x - v.x| < wx)
// with q.y >= v.y + wx would give n . (q - v) > -|n_x| wx + n_y wx >= 0, so
// v lies within wx below its column's highest point (the other three cases
// likewise). Keeping the points within that band of their column's or row's
// extremes therefore keeps every vertex, and the hull is unchanged. The
// column index is monotone in x, so a counting sort by column followed by
// small sorts within each column sorts the survivors. Hulls of a frame's
// clusters (~50 hulls of 10^2-10^4 points, about 10^5 in all) were ~17 % of
// a Classify's CPU, most of it in the full sort.
void SortForChain(std::vector<Vec2>* pts) {
  const std::size_t n = pts->size();
  auto plain = [pts] { std::sort(pts->begin(), pts->end(), LessXY()); };
  if (n < 256) return plain();
  Vec2 lo = (*pts)[0], hi = (*pts)[0];
  for (const Vec2& p : *pts) {
    if (!p.allFinite()) return plain();  // no bucket for it
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  const int c = static_cast<int>(
      std::clamp(std::sqrt(static_cast<double>(n)), 16.0, 1024.0));
  const double wx = (hi.x() - lo.x()) / c, wy = (hi.y() - lo.y()) / c;
  if (!(wx > 0.0) || !(wy > 0.0) || !std::isfinite(wx) || !std::isfinite(wy)) {
    return plain();  // collinear along an axis
  }
  const double ix = 1.0 / wx, iy = 1.0 / wy;
  const double inf = std::numeric_limits<double>::infinity();
  std::vector<double> col_lo(c, inf), col_hi(c, -inf), row_lo(c, inf),
      row_hi(c, -inf);
  std::vector<uint16_t> col(n), row(n);
  for (std::size_t k = 0; k < n; ++k) {
    const Vec2& p = (*pts)[k];
    const int i = std::clamp(static_cast<int>((p.x() - lo.x()) * ix), 0, c - 1);
    const int j = std::clamp(static_cast<int>((p.y() - lo.y()) * iy), 0, c - 1);
    col[k] = static_cast<uint16_t>(i);
    row[k] = static_cast<uint16_t>(j);
    col_lo[i] = std::min(col_lo[i], p.y());
    col_hi[i] = std::max(col_hi[i], p.y());
    row_lo[j] = std::min(row_lo[j], p.x());
    row_hi[j] = std::max(row_hi[j], p.x());
  }
  // Twice the proof's band: the buckets are computed in rounded arithmetic.
  const double bx = 2.0 * wx, by = 2.0 * wy;
  std::vector<uint32_t> start(c + 1, 0);
  std::vector<char> keep(n);
  for (std::size_t k = 0; k < n; ++k) {
    const Vec2& p = (*pts)[k];
    const int i = col[k], j = row[k];
    keep[k] = !(p.y() < col_hi[i] - bx && p.y() > col_lo[i] + bx &&
                p.x() < row_hi[j] - by && p.x() > row_lo[j] + by);
    start[i + 1] += keep[k];
  }
  for (int i = 0; i < c; ++i) start[i + 1] += start[i];
  std::vector<Vec2> sorted(start[c]);
  std::vector<uint32_t> next(start.begin(), start.end() - 1);
  for (std::size_t k = 0; k < n; ++k) {
    if (keep[k]) sorted[next[col[k]]++] = (*pts)[k];
  }
  for (int i = 0; i < c; ++i) {
    std::sort(sorted.begin() + start[i], sorted.begin() + start[i + 1],
              LessXY());
  }
  *pts = std::move(sorted);
}

}  // namespace

std::vector<Vec2> ConvexHull(std::vector<Vec2> pts) {
  pts.erase(std::remove_if(pts.begin(), pts.end(),
                           [](const Vec2& p) { return !p.allFinite(); }),
            pts.end());
  SortForChain(&pts);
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
