#include "crease_split.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <deque>
#include <map>
#include <numeric>

#include "planar.h"
#include "scene_refine.h"
#include "union_find.h"

namespace mugshot {
namespace internal {
namespace {

// Widest band of edge cells judged across, in cells.
constexpr int kMaxBand = 2;

struct Cell {
  int points = 0;
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  Eigen::Matrix3d outer = Eigen::Matrix3d::Zero();
  Eigen::Vector3f centroid = Eigen::Vector3f::Zero();
  Eigen::Vector3f normal = Eigen::Vector3f::Zero();
  bool good = false;
  int piece = -1;  // union-find root over good cells, then final piece
  int part = -1;   // connected part of the cluster (all non-empty cells)
};

using internal::FindRoot;
using internal::JoinLowerRoot;

bool Finite(const Point& p) {
  return std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z);
}

// Whether neighbouring good cells a and b belong to different objects.
// cells_apart: 1 for neighbours, k across a band of k - 1 edge cells.
bool Cut(const Cell& a, const Cell& b, int cells_apart, const CreaseRule& rule) {
  const float cos_ab = std::clamp(a.normal.dot(b.normal), -1.0f, 1.0f);
  const float angle = std::acos(cos_ab) * 180.0f / static_cast<float>(M_PI);
  const Eigen::Vector3f d = a.centroid - b.centroid;
  const float len = d.norm();
  if (len <= 0.0f) return false;
  // A smooth concave surface (a bowl's inside) bends by about concave_deg
  // per cell at most: across k cells it may bend k times as much.
  if (angle <= std::min(rule.concave_deg * cells_apart, rule.max_concave_deg)) {
    return false;
  }
  // Concave when a's normal leans less along a - b than b's: the surfaces
  // fold towards each other (LCCP's criterion).
  return (a.normal - b.normal).dot(d / len) < 0.0f;
}

// Nearly parallel surfaces, each off the other's plane.
bool Step(const Cell& a, const Cell& b, const CreaseRule& rule) {
  const Eigen::Vector3f d = a.centroid - b.centroid;
  return a.normal.dot(b.normal) >
             std::cos(rule.parallel_deg * static_cast<float>(M_PI) / 180.0f) &&
         std::abs(a.normal.dot(d)) > rule.step_m &&
         std::abs(b.normal.dot(d)) > rule.step_m;
}

// The supporting plane: unit normal towards the sensor, offset, and an
// in-plane basis for footprints.
struct PlaneFrame2D {
  Eigen::Vector3f n = Eigen::Vector3f::UnitY();
  float d = 0.0f;
  Eigen::Vector3f e1 = Eigen::Vector3f::UnitX(), e2 = Eigen::Vector3f::UnitZ();
  explicit PlaneFrame2D(const Eigen::Vector4f& plane) {
    n = plane.head<3>().normalized();
    d = plane[3] / plane.head<3>().norm();
    e1 = n.unitOrthogonal();
    e2 = n.cross(e1);
  }
  float Height(const Eigen::Vector3f& p) const { return n.dot(p) + d; }
};

double Area(const std::vector<Eigen::Vector2d>& poly) {
  double a = 0;
  for (std::size_t i = 0; i < poly.size(); ++i) {
    const Eigen::Vector2d& p = poly[i];
    const Eigen::Vector2d& q = poly[(i + 1) % poly.size()];
    a += p.x() * q.y() - p.y() * q.x();
  }
  return std::abs(a) / 2;
}

// Intersection of two counter-clockwise convex polygons (Sutherland-Hodgman).
std::vector<Eigen::Vector2d> Clip(std::vector<Eigen::Vector2d> subject,
                                  const std::vector<Eigen::Vector2d>& clip) {
  for (std::size_t e = 0; e < clip.size() && !subject.empty(); ++e) {
    const Eigen::Vector2d a = clip[e], b = clip[(e + 1) % clip.size()];
    auto side = [&](const Eigen::Vector2d& p) {
      return (b.x() - a.x()) * (p.y() - a.y()) - (b.y() - a.y()) * (p.x() - a.x());
    };
    std::vector<Eigen::Vector2d> out;
    for (std::size_t i = 0; i < subject.size(); ++i) {
      const Eigen::Vector2d p = subject[i], q = subject[(i + 1) % subject.size()];
      const double sp = side(p), sq = side(q);
      if (sp >= 0) out.push_back(p);
      if ((sp >= 0) != (sq >= 0)) out.push_back(p + (q - p) * (sp / (sp - sq)));
    }
    subject = std::move(out);
  }
  return subject;
}

std::vector<Eigen::Vector2d> Footprint(const Cloud& scene,
                                       const std::vector<int>& idx,
                                       const PlaneFrame2D& plane) {
  std::vector<Eigen::Vector2d> pts;
  pts.reserve(idx.size());
  for (int i : idx) {
    if (!Finite(scene[i])) continue;
    const Eigen::Vector3f p = scene[i].getVector3fMap();
    pts.emplace_back(plane.e1.dot(p), plane.e2.dot(p));
  }
  return ConvexHull(std::move(pts));
}

// Height above the plane below which `share` of the points lie.
float HeightQuantile(const Cloud& scene, const std::vector<int>& idx,
                     const PlaneFrame2D& plane, double share) {
  std::vector<float> h;
  for (int i : idx) {
    if (Finite(scene[i])) h.push_back(plane.Height(scene[i].getVector3fMap()));
  }
  if (h.empty()) return 0.0f;
  const std::size_t k = std::min(h.size() - 1, static_cast<std::size_t>(share * h.size()));
  std::nth_element(h.begin(), h.begin() + k, h.end());
  return h[k];
}

// Whether `upper` rests on an upward-facing surface of piece `lower_piece`
// at its base: at least rule.min_support_share of the lower piece's points
// lie in good cells that face up (within rule.support_deg of the plane's
// normal) at the upper piece's base height (within rule.support_band_m).
bool RestsOn(const Cloud& scene, const std::vector<int>& upper,
             const std::vector<Cell>& cells, int lower_piece, int lower_points,
             const PlaneFrame2D& plane, const CreaseRule& rule) {
  const float base = HeightQuantile(scene, upper, plane, 0.05);
  if (base < rule.min_stack_height_m) return false;  // on the table itself
  const float cos_up = std::cos(rule.support_deg * static_cast<float>(M_PI) / 180.0f);
  int support = 0;
  for (const Cell& c : cells) {
    if (!c.good || c.piece != lower_piece) continue;
    if (c.normal.dot(plane.n) < cos_up) continue;
    if (std::abs(plane.Height(c.centroid) - base) > rule.support_band_m) continue;
    support += c.points;
  }
  return support >= rule.min_support_share * lower_points;
}

Cloud::Ptr PointsOf(const Cloud& scene, const std::vector<int>& idx) {
  Cloud::Ptr c(new Cloud);
  c->reserve(idx.size());
  for (int i : idx) {
    if (Finite(scene[i])) c->push_back(scene[i]);
  }
  return c;
}

// Whether either piece is hollow towards the sensor: a hollow object's
// inside, beside its front wall.
bool Halves(const Cloud& scene, const std::vector<int>& a,
            const std::vector<int>& b, const PlaneFrame2D& plane,
            const CreaseRule& rule) {
  Cloud::Ptr ca = PointsOf(scene, a), cb = PointsOf(scene, b);
  return ConcavityTowardSensor(*cb, plane.n) >= rule.min_hollow ||
         ConcavityTowardSensor(*ca, plane.n) >= rule.min_hollow;
}

// Whether the visible surface of pieces a and b together is one upright
// solid of revolution (a mug, a can, a bowl): their points, projected on
// the plane, lie on one circle (Kasa's algebraic fit, refitted once without
// the points beyond twice the median residual: a handle), that circle
// spans at least rule.min_revolution_arc_deg of it, its radius is at most
// the footprint's diameter (a straight front would fit a huge one), and each
// piece keeps to it (median residual within rule.revolution_fit of the
// radius or rule.revolution_noise_m, the larger). A mug whose handle faces the sensor has concave
// creases down both sides of the handle, and its two halves are each a
// half-disc standing on the table, side by side; two cans or boxes side by
// side do not share one circle.
bool OneSolidOfRevolution(const Cloud& scene, const std::vector<int>& a,
                          const std::vector<int>& b, const PlaneFrame2D& plane,
                          const CreaseRule& rule) {
  std::vector<Eigen::Vector2d> pts;
  std::vector<char> in_a;
  for (const auto* idx : {&a, &b}) {
    for (int i : *idx) {
      if (!Finite(scene[i])) continue;
      const Eigen::Vector3f p = scene[i].getVector3fMap();
      pts.emplace_back(plane.e1.dot(p), plane.e2.dot(p));
      in_a.push_back(idx == &a);
    }
  }
  if (pts.size() < 10) return false;
  std::vector<char> use(pts.size(), 1);
  Eigen::Vector2d centre = Eigen::Vector2d::Zero();
  double radius = 0.0;
  std::vector<double> residual(pts.size());
  for (int pass = 0; pass < 2; ++pass) {
    // x^2 + y^2 + D x + E y + F = 0 in least squares, about the mean.
    Eigen::Vector2d mean = Eigen::Vector2d::Zero();
    int n = 0;
    for (std::size_t i = 0; i < pts.size(); ++i) {
      if (use[i]) {
        mean += pts[i];
        ++n;
      }
    }
    if (n < 10) return false;
    mean /= n;
    Eigen::Matrix3d ata = Eigen::Matrix3d::Zero();
    Eigen::Vector3d atb = Eigen::Vector3d::Zero();
    for (std::size_t i = 0; i < pts.size(); ++i) {
      if (!use[i]) continue;
      const Eigen::Vector2d q = pts[i] - mean;
      const Eigen::Vector3d row(q.x(), q.y(), 1.0);
      ata += row * row.transpose();
      atb -= row * q.squaredNorm();
    }
    const Eigen::Vector3d def = ata.ldlt().solve(atb);
    if (!def.allFinite()) return false;
    const Eigen::Vector2d c(-def[0] / 2, -def[1] / 2);
    const double r2 = c.squaredNorm() - def[2];
    if (!(r2 > 0.0)) return false;
    centre = c + mean;
    radius = std::sqrt(r2);
    for (std::size_t i = 0; i < pts.size(); ++i) {
      residual[i] = std::abs((pts[i] - centre).norm() - radius);
    }
    std::vector<double> r = residual;
    std::nth_element(r.begin(), r.begin() + r.size() / 2, r.end());
    const double cutoff = 2.0 * r[r.size() / 2];
    for (std::size_t i = 0; i < pts.size(); ++i) use[i] = residual[i] <= cutoff;
  }
  // The circle's radius against the footprint's diameter.
  double diameter = 0.0;
  const std::vector<Eigen::Vector2d> hull = ConvexHull(pts);
  for (const auto& p : hull) {
    for (const auto& q : hull) diameter = std::max(diameter, (p - q).norm());
  }
  if (radius > diameter) return false;
  // Each piece keeps to the circle.
  const double tolerance =
      std::max<double>(rule.revolution_noise_m, rule.revolution_fit * radius);
  for (const char piece : {char(1), char(0)}) {
    std::vector<double> r;
    for (std::size_t i = 0; i < pts.size(); ++i) {
      if (in_a[i] == piece) r.push_back(residual[i]);
    }
    if (r.empty()) return false;
    std::nth_element(r.begin(), r.begin() + r.size() / 2, r.end());
    if (r[r.size() / 2] > tolerance) return false;
  }
  // The arc they cover: the largest gap between the kept points' angles
  // about the centre leaves the rest.
  std::vector<double> angle;
  for (std::size_t i = 0; i < pts.size(); ++i) {
    if (use[i]) {
      const Eigen::Vector2d d = pts[i] - centre;
      angle.push_back(std::atan2(d.y(), d.x()));
    }
  }
  std::sort(angle.begin(), angle.end());
  double gap = 2 * M_PI - (angle.back() - angle.front());
  for (std::size_t i = 1; i < angle.size(); ++i) {
    gap = std::max(gap, angle[i] - angle[i - 1]);
  }
  const double arc_deg = (2 * M_PI - gap) * 180.0 / M_PI;
  return arc_deg >= rule.min_revolution_arc_deg;
}

// Whether piece p (points idx) is an object apart from its part's largest
// piece `host`: their footprints on the plane hardly overlap (side by
// side), or one rests on a face of the other (stacked). One object's
// pieces do neither: a mug's inside lies within its outer wall's footprint
// and stands on no face of it.
bool Separate(const Cloud& scene, const std::vector<int>& idx,
              const std::vector<int>& host_idx, const std::vector<Cell>& cells,
              int p, int host, const PlaneFrame2D& plane,
              const CreaseRule& rule) {
  const auto a = Footprint(scene, idx, plane);
  const auto b = Footprint(scene, host_idx, plane);
  if (a.size() < 3 || b.size() < 3) return false;
  const double smaller = std::min(Area(a), Area(b));
  if (!(smaller > 0)) return false;
  if (Area(Clip(a, b)) < rule.max_footprint_overlap * smaller) {
    // Side by side, each standing on the table: a handle or a teddy's arm
    // beside its body does not reach down to it. Nor is either hollow: the
    // inside of a mug or a bowl seen from above, beside its outer wall.
    if (HeightQuantile(scene, idx, plane, 0.05) >= rule.min_stack_height_m ||
        HeightQuantile(scene, host_idx, plane, 0.05) >= rule.min_stack_height_m) {
      return false;
    }
    return !Halves(scene, idx, host_idx, plane, rule) &&
           !OneSolidOfRevolution(scene, idx, host_idx, plane, rule);
  }
  return RestsOn(scene, idx, cells, host, static_cast<int>(host_idx.size()),
                 plane, rule) ||
         RestsOn(scene, host_idx, cells, p, static_cast<int>(idx.size()),
                 plane, rule);
}

// Whether p lies inside (or on) the counter-clockwise convex polygon.
bool InsideConvex(const std::vector<Eigen::Vector2d>& poly,
                  const Eigen::Vector2d& p) {
  if (poly.size() < 3) return false;
  for (std::size_t e = 0; e < poly.size(); ++e) {
    const Eigen::Vector2d a = poly[e], b = poly[(e + 1) % poly.size()];
    if ((b.x() - a.x()) * (p.y() - a.y()) - (b.y() - a.y()) * (p.x() - a.x()) <
        0.0) {
      return false;
    }
  }
  return true;
}

// A box standing on the top of another, its front face flush with the
// lower box's: the two front faces are one plane from the table up, so no
// crease parts them. The lower box's top still shows beside the upper box:
// a flat, up-facing level of the object (its cells within rule.step_m of
// one height, at least rule.min_stack_height_m above the table, holding
// rule.min_support_share of the object's points) that lies outside the
// footprint of everything above it (less than rule.max_footprint_overlap
// of its points inside), with a top of its own higher up. Then the points
// above that level (by more than rule.step_m / 2, the level's own cells
// excepted) are the upper object, if it and the rest each hold
// rule.min_piece_share of the points. One object's inside bottom (a
// mug's, a tray's) lies within the footprint of its walls, and lies too
// low; a single box has nothing above its top. Returns false, leaving
// *upper and *lower alone, when idx is one object.
template <typename CellOf>
bool SplitAtSupportLevel(const Cloud& scene, const std::vector<int>& idx,
                         const std::vector<Cell>& cells, CellOf cell_of,
                         const PlaneFrame2D& plane, const CreaseRule& rule,
                         std::vector<int>* upper, std::vector<int>* lower) {
  const std::size_t min_share = static_cast<std::size_t>(
      std::max<double>(rule.min_points, rule.min_piece_share * idx.size()));
  if (idx.size() < 2 * min_share) return false;
  const float cos_up =
      std::cos(rule.support_deg * static_cast<float>(M_PI) / 180.0f);
  // The object's flat, up-facing cells, by height.
  std::vector<char> mine(cells.size(), 0);
  for (int i : idx) mine[cell_of(i)] = 1;
  std::vector<std::pair<float, int>> flat;  // (height, cell)
  for (std::size_t a = 0; a < cells.size(); ++a) {
    const Cell& c = cells[a];
    if (!mine[a] || !c.good || c.normal.dot(plane.n) < cos_up) continue;
    flat.emplace_back(plane.Height(c.centroid), static_cast<int>(a));
  }
  std::sort(flat.begin(), flat.end());
  const float half = 0.5f * rule.step_m;
  for (std::size_t k = 0; k < flat.size();) {
    // One level: the flat cells within half a step of the lowest one left.
    std::size_t end = k;
    long level_points = 0;
    double hsum = 0.0;
    while (end < flat.size() && flat[end].first - flat[k].first <= 2 * half) {
      level_points += cells[flat[end].second].points;
      hsum += static_cast<double>(flat[end].first) *
              cells[flat[end].second].points;
      ++end;
    }
    const std::size_t first = k;
    k = end;
    const float level = static_cast<float>(hsum / std::max(1L, level_points));
    if (level < rule.min_stack_height_m ||
        level_points < rule.min_points ||
        level_points < rule.min_support_share * static_cast<double>(idx.size())) {
      continue;
    }
    long top_points = 0;  // a top of its own above the level
    for (std::size_t j = end; j < flat.size(); ++j) {
      if (flat[j].first > level + rule.step_m) {
        top_points += cells[flat[j].second].points;
      }
    }
    if (top_points < 2 * rule.min_cell_points) continue;
    std::vector<char> in_level(cells.size(), 0);
    for (std::size_t j = first; j < end; ++j) in_level[flat[j].second] = 1;
    std::vector<int> up, down;
    for (int i : idx) {
      const bool above =
          !in_level[cell_of(i)] && Finite(scene[i]) &&
          plane.Height(scene[i].getVector3fMap()) > level + half;
      (above ? up : down).push_back(i);
    }
    if (up.size() < min_share || down.size() < min_share) continue;
    const auto footprint = Footprint(scene, up, plane);
    long covered = 0;
    for (std::size_t j = first; j < end; ++j) {
      const Cell& c = cells[flat[j].second];
      if (InsideConvex(footprint, Eigen::Vector2d(plane.e1.dot(c.centroid),
                                                  plane.e2.dot(c.centroid)))) {
        covered += c.points;
      }
    }
    if (covered >= rule.max_footprint_overlap * level_points) continue;
    *upper = std::move(up);
    *lower = std::move(down);
    return true;
  }
  return false;
}

// One cluster's pieces: the first keeps the cluster's identity.
std::vector<std::vector<int>> Split(const Cloud& scene, const ObjectCluster& o,
                                    const PlaneFrame2D& plane,
                                    const CreaseRule& rule) {
  const int w = static_cast<int>(scene.width);
  const int cpx = std::max(2, rule.cell_px);
  int u0 = w, v0 = static_cast<int>(scene.height), u1 = -1, v1 = -1;
  for (int i : o.indices) {
    const int u = i % w, v = i / w;
    u0 = std::min(u0, u);
    u1 = std::max(u1, u);
    v0 = std::min(v0, v);
    v1 = std::max(v1, v);
  }
  if (u1 < 0) return {o.indices};
  const int cu0 = u0 / cpx, cv0 = v0 / cpx;
  const int cw = u1 / cpx - cu0 + 1, ch = v1 / cpx - cv0 + 1;
  std::vector<Cell> cells(static_cast<std::size_t>(cw) * ch);
  auto cell_of = [&](int i) {
    return (i / w / cpx - cv0) * cw + (i % w / cpx - cu0);
  };
  for (int i : o.indices) {
    const Point& p = scene[i];
    if (!Finite(p)) continue;
    Cell& c = cells[cell_of(i)];
    const Eigen::Vector3d q = p.getVector3fMap().cast<double>();
    ++c.points;
    c.sum += q;
    c.outer += q * q.transpose();
  }
  for (Cell& c : cells) {
    if (c.points < rule.min_cell_points) continue;
    const Eigen::Vector3d mean = c.sum / c.points;
    const Eigen::Matrix3d cov = c.outer / c.points - mean * mean.transpose();
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(cov);
    const Eigen::Vector3d ev = es.eigenvalues().cwiseMax(0.0);
    const double total = ev.sum();
    if (!(total > 0.0) || ev[0] / total > rule.max_curvature) continue;
    c.centroid = mean.cast<float>();
    c.normal = es.eigenvectors().col(0).cast<float>().normalized();
    if (c.normal.dot(c.centroid) > 0.0f) c.normal = -c.normal;  // to the sensor

    c.good = true;
  }

  // Parts: non-empty cells joined across every edge; pieces: good cells
  // joined across edges that are not creases.
  const int n = cw * ch;
  std::vector<int> part(n), piece(n);
  std::iota(part.begin(), part.end(), 0);
  std::iota(piece.begin(), piece.end(), 0);
  for (int y = 0; y < ch; ++y) {
    for (int x = 0; x < cw; ++x) {
      const int a = y * cw + x;
      if (cells[a].points == 0) continue;
      for (const int b : {x + 1 < cw ? a + 1 : -1, y + 1 < ch ? a + cw : -1}) {
        if (b < 0 || cells[b].points == 0) continue;
        JoinLowerRoot(part, a, b);
        if (cells[a].good && cells[b].good && !Cut(cells[a], cells[b], 1, rule) &&
            !Step(cells[a], cells[b], rule)) {
          JoinLowerRoot(piece, a, b);
        }
      }
      // A band of cells that straddle an edge (not good) would otherwise
      // part the surfaces on its two sides, convex or not: judge the good
      // cells across it, up to kMaxBand cells apart along a row or column.
      if (!cells[a].good) continue;
      for (const int step : {1, cw}) {
        const int limit = step == 1 ? cw - 1 - x : ch - 1 - y;
        for (int k = 2; k <= std::min(kMaxBand + 1, limit); ++k) {
          const int m = a + (k - 1) * step;
          if (cells[m].points == 0 || cells[m].good) break;
          const int b = a + k * step;
          if (cells[b].points == 0) break;
          if (!cells[b].good) continue;
          if (!Cut(cells[a], cells[b], k, rule) && !Step(cells[a], cells[b], rule)) {
            JoinLowerRoot(piece, a, b);
          }
          break;
        }
      }
    }
  }
  // Cells that are not good take the piece of the nearest good cell of
  // their part (breadth first, in cell order: deterministic).
  std::deque<int> queue;
  for (int a = 0; a < n; ++a) {
    cells[a].part = cells[a].points ? FindRoot(part, a) : -1;
    if (cells[a].good) {
      cells[a].piece = FindRoot(piece, a);
      queue.push_back(a);
    }
  }
  while (!queue.empty()) {
    const int a = queue.front();
    queue.pop_front();
    const int x = a % cw, y = a / cw;
    for (const int b : {x > 0 ? a - 1 : -1, x + 1 < cw ? a + 1 : -1,
                        y > 0 ? a - cw : -1, y + 1 < ch ? a + cw : -1}) {
      if (b < 0 || cells[b].points == 0 || cells[b].piece >= 0) continue;
      cells[b].piece = cells[a].piece;
      queue.push_back(b);
    }
  }
  // A part without a good cell is one piece.
  for (int a = 0; a < n; ++a) {
    if (cells[a].points && cells[a].piece < 0) cells[a].piece = n + cells[a].part;
  }

  // Small pieces rejoin the neighbour they share the most cell edges with,
  // smallest first, until every piece is large enough or alone in its part.
  std::map<int, int> size;  // piece -> points
  std::map<int, int> part_size;
  for (const Cell& c : cells) {
    if (!c.points) continue;
    size[c.piece] += c.points;
    part_size[c.part] += c.points;
  }
  std::vector<int> merged(2 * n + 1);
  std::iota(merged.begin(), merged.end(), 0);
  for (bool changed = true; changed;) {
    changed = false;
    std::map<int, int> cur;  // root -> points
    std::map<int, int> part_of;
    for (const auto& [p, s] : size) cur[FindRoot(merged, p)] += s;
    for (const Cell& c : cells) {
      if (c.points) part_of[FindRoot(merged, c.piece)] = c.part;
    }
    std::vector<std::pair<int, int>> order(cur.begin(), cur.end());
    std::sort(order.begin(), order.end(), [](const auto& a, const auto& b) {
      return a.second != b.second ? a.second < b.second : a.first < b.first;
    });
    for (const auto& [p, s] : order) {
      const int psize = part_size[part_of[p]];
      if (s >= rule.min_points && s >= rule.min_piece_share * psize) continue;
      if (s == psize) continue;  // alone in its part
      std::map<int, int> shared;
      for (int y = 0; y < ch; ++y) {
        for (int x = 0; x < cw; ++x) {
          const int a = y * cw + x;
          if (!cells[a].points || FindRoot(merged, cells[a].piece) != p) continue;
          for (const int b : {x > 0 ? a - 1 : -1, x + 1 < cw ? a + 1 : -1,
                              y > 0 ? a - cw : -1, y + 1 < ch ? a + cw : -1}) {
            if (b < 0 || !cells[b].points) continue;
            const int q = FindRoot(merged, cells[b].piece);
            if (q != p) ++shared[q];
          }
        }
      }
      if (shared.empty()) continue;
      int best = shared.begin()->first;
      for (const auto& [q, k] : shared) {
        if (k > shared[best]) best = q;
      }
      merged[FindRoot(merged, p)] = FindRoot(merged, best);
      changed = true;
      break;  // sizes changed: recompute the order
    }
  }
  for (Cell& c : cells) {
    if (c.points) c.piece = FindRoot(merged, c.piece);
  }

  // Each point takes its cell's piece, or, on a boundary between pieces,
  // the piece of the neighbouring good cell whose plane it fits best.
  std::map<int, std::vector<int>> points;  // piece -> indices
  for (int i : o.indices) {
    const int a = cell_of(i);
    const Cell& own = cells[a];
    int chosen = own.piece;
    if (own.points && Finite(scene[i])) {
      const Eigen::Vector3f p = scene[i].getVector3fMap();
      const int x = a % cw, y = a / cw;
      float best = std::numeric_limits<float>::max();
      bool boundary = false;
      for (int dy = -1; dy <= 1; ++dy) {
        for (int dx = -1; dx <= 1; ++dx) {
          if (x + dx < 0 || x + dx >= cw || y + dy < 0 || y + dy >= ch) continue;
          const Cell& c = cells[a + dy * cw + dx];
          if (c.points && c.piece != own.piece) boundary = true;
        }
      }
      if (boundary) {
        for (int dy = -1; dy <= 1; ++dy) {
          for (int dx = -1; dx <= 1; ++dx) {
            if (x + dx < 0 || x + dx >= cw || y + dy < 0 || y + dy >= ch) continue;
            const Cell& c = cells[a + dy * cw + dx];
            if (!c.good) continue;
            const float cost = std::abs(c.normal.dot(p - c.centroid)) +
                               0.1f * (p - c.centroid).norm();
            if (cost < best) {
              best = cost;
              chosen = c.piece;
            }
          }
        }
      }
    }
    points[chosen].push_back(i);
  }

  // The largest piece of every part stays with the cluster; another piece
  // of the part leaves it only as a physically separate object.
  std::map<int, std::pair<int, int>> largest;  // part -> (points, piece)
  std::map<int, int> part_of_piece;
  for (const Cell& c : cells) {
    if (!c.points) continue;
    part_of_piece[c.piece] = c.part;
    auto& l = largest[c.part];
    const int s = static_cast<int>(points[c.piece].size());
    if (s > l.first || (s == l.first && c.piece < l.second)) l = {s, c.piece};
  }
  std::vector<std::vector<int>> out(1);
  std::map<int, bool> main;
  for (const auto& [p, l] : largest) main[l.second] = true;
  for (auto& [p, idx] : points) {
    const int host = largest[part_of_piece[p]].second;
    if (main.count(p) ||
        !Separate(scene, idx, points[host], cells, p, host, plane, rule)) {
      out[0].insert(out[0].end(), idx.begin(), idx.end());
    } else {
      out.push_back(std::move(idx));
    }
  }
  const std::size_t objects = out.size();
  for (std::size_t g = 0; g < objects; ++g) {
    std::vector<int> upper, lower;
    if (SplitAtSupportLevel(scene, out[g], cells, cell_of, plane, rule, &upper,
                            &lower)) {
      out[g] = std::move(lower);
      out.push_back(std::move(upper));
    }
  }
  return out;
}

}  // namespace

std::vector<ObjectCluster> SplitAtCreases(const Cloud& scene,
                                          std::vector<ObjectCluster> objects,
                                          const Eigen::Vector4f& plane,
                                          const CreaseRule& rule) {
  if (scene.height <= 1 || scene.width == 0) return objects;
  if (!(plane.head<3>().norm() > 0.0f)) return objects;
  const PlaneFrame2D frame(plane);
  std::vector<ObjectCluster> out;
  for (ObjectCluster& o : objects) {
    std::vector<std::vector<int>> pieces = Split(scene, o, frame, rule);
    if (pieces.size() == 1) {
      out.push_back(std::move(o));
      continue;
    }
    for (std::vector<int>& p : pieces) out.push_back(ClusterFromIndices(scene, std::move(p)));
  }
  std::stable_sort(out.begin(), out.end(),
                   [](const ObjectCluster& a, const ObjectCluster& b) {
                     return a.indices.size() > b.indices.size();
                   });
  return out;
}

}  // namespace internal
}  // namespace mugshot
