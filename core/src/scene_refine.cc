#include "scene_refine.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <optional>
#include <utility>

#include "parallel.h"
#include "planar.h"
#include "union_find.h"

namespace mugshot {
namespace internal {
namespace {

bool Finite(const Point& p) {
  return std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z);
}

constexpr int kNoiseBins = 8;
constexpr int kMinNoiseSamples = 400;
constexpr float kMadToSigma = 1.4826f;
constexpr size_t kFootprintPoints = 2048;
// Grazing table points (ray within ~17 deg of the surface) would turn a
// small normal residual into a huge axial one; they are left out.
constexpr float kMinRayNormalCos = 0.3f;

float Median(std::vector<float>* v) {
  if (v->empty()) return 0.0f;
  auto mid = v->begin() + static_cast<std::ptrdiff_t>(v->size() / 2);
  std::nth_element(v->begin(), mid, v->end());
  return *mid;
}

// 1.4826 * MAD, re-estimated twice on the residuals within 2.5 sigma of
// the median: object bases in the band sit on one side only and would
// otherwise inflate the spread (15 % of such points: +30 % at short range).
float RobustSigma(std::vector<float> r) {
  float sigma = 0.0f;
  for (int pass = 0; pass < 3 && !r.empty(); ++pass) {
    std::vector<float> dev = r;
    const float med = Median(&dev);
    for (float& e : dev) e = std::abs(e - med);
    sigma = kMadToSigma * Median(&dev);
    if (!(sigma > 0.0f)) break;
    std::vector<float> kept;
    kept.reserve(r.size());
    for (float e : r) {
      if (std::abs(e - med) <= 2.5f * sigma) kept.push_back(e);
    }
    r.swap(kept);
  }
  return sigma;
}

// Orthonormal in-plane axes (any rotation about the normal will do: only
// areas are compared).
std::pair<Eigen::Vector3f, Eigen::Vector3f> PlaneAxes(
    const Eigen::Vector3f& n) {
  const Eigen::Vector3f helper = std::abs(n.x()) < 0.9f
                                     ? Eigen::Vector3f::UnitX()
                                     : Eigen::Vector3f::UnitY();
  Eigen::Vector3f u = n.cross(helper).normalized();
  Eigen::Vector3f v = n.cross(u);
  return {u, v};
}

std::vector<Eigen::Vector2d> Footprint(const Cloud& cloud,
                                       const Eigen::Vector3f& u,
                                       const Eigen::Vector3f& v) {
  // The hull only decides overlaps of >= half a footprint: ~2k points of
  // a large cluster bound it as well as all of them, at a tenth of the sort.
  const size_t step = std::max<size_t>(1, cloud.size() / kFootprintPoints);
  std::vector<Eigen::Vector2d> pts;
  pts.reserve(cloud.size() / step + 1);
  for (size_t i = 0; i < cloud.size(); i += step) {
    const Point& p = cloud.points[i];
    if (!Finite(p)) {
      continue;
    }
    const Eigen::Vector3f q(p.x, p.y, p.z);
    pts.emplace_back(q.dot(u), q.dot(v));
  }
  return ConvexHull(std::move(pts));
}

// Keeps the part of `poly` on the left of the directed edge a->b.
std::vector<Eigen::Vector2d> ClipLeft(const std::vector<Eigen::Vector2d>& poly,
                                      const Eigen::Vector2d& a,
                                      const Eigen::Vector2d& b) {
  auto side = [&](const Eigen::Vector2d& p) {
    const Eigen::Vector2d e = b - a;
    const Eigen::Vector2d w = p - a;
    return e.x() * w.y() - e.y() * w.x();
  };
  std::vector<Eigen::Vector2d> out;
  const size_t n = poly.size();
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector2d& cur = poly[i];
    const Eigen::Vector2d& next = poly[(i + 1) % n];
    const double sc = side(cur);
    const double sn = side(next);
    if (sc >= 0) out.push_back(cur);
    if ((sc >= 0) != (sn >= 0)) {
      const double t = sc / (sc - sn);
      out.push_back(cur + t * (next - cur));
    }
  }
  return out;
}

}  // namespace

double PolygonArea(const std::vector<Eigen::Vector2d>& poly) {
  if (poly.size() < 3) return 0.0;
  double twice = 0.0;
  for (size_t i = 0; i < poly.size(); ++i) {
    const Eigen::Vector2d& a = poly[i];
    const Eigen::Vector2d& b = poly[(i + 1) % poly.size()];
    twice += a.x() * b.y() - a.y() * b.x();
  }
  return std::abs(twice) * 0.5;
}

double ConvexIntersectionArea(const std::vector<Eigen::Vector2d>& a,
                              const std::vector<Eigen::Vector2d>& b) {
  if (a.size() < 3 || b.size() < 3) return 0.0;
  std::vector<Eigen::Vector2d> clipped = a;
  for (size_t i = 0; i < b.size() && !clipped.empty(); ++i) {
    clipped = ClipLeft(clipped, b[i], b[(i + 1) % b.size()]);
  }
  return PolygonArea(clipped);
}

namespace {

double Cross2(const Eigen::Vector2d& o, const Eigen::Vector2d& a,
              const Eigen::Vector2d& b) {
  return (a.x() - o.x()) * (b.y() - o.y()) - (a.y() - o.y()) * (b.x() - o.x());
}

double PointSegmentDistance(const Eigen::Vector2d& p, const Eigen::Vector2d& a,
                            const Eigen::Vector2d& b) {
  const Eigen::Vector2d d = b - a;
  const double len_sq = d.squaredNorm();
  const double t =
      len_sq > 0 ? std::clamp((p - a).dot(d) / len_sq, 0.0, 1.0) : 0.0;
  return (p - (a + t * d)).norm();
}

// Counter-clockwise convex polygon of >= 3 vertices; boundary counts.
bool InsideConvex(const std::vector<Eigen::Vector2d>& poly,
                  const Eigen::Vector2d& q) {
  if (poly.size() < 3) return false;
  for (size_t i = 0; i < poly.size(); ++i) {
    if (Cross2(poly[i], poly[(i + 1) % poly.size()], q) < 0) return false;
  }
  return true;
}

bool SegmentsIntersect(const Eigen::Vector2d& a, const Eigen::Vector2d& b,
                       const Eigen::Vector2d& c, const Eigen::Vector2d& d) {
  const double d1 = Cross2(c, d, a), d2 = Cross2(c, d, b);
  const double d3 = Cross2(a, b, c), d4 = Cross2(a, b, d);
  return ((d1 > 0 && d2 < 0) || (d1 < 0 && d2 > 0)) &&
         ((d3 > 0 && d4 < 0) || (d3 < 0 && d4 > 0));
}

}  // namespace

double ConvexDistance(const std::vector<Eigen::Vector2d>& a,
                      const std::vector<Eigen::Vector2d>& b) {
  if (a.empty() || b.empty()) return std::numeric_limits<double>::infinity();
  for (const Eigen::Vector2d& p : a) {
    if (InsideConvex(b, p)) return 0.0;
  }
  for (const Eigen::Vector2d& p : b) {
    if (InsideConvex(a, p)) return 0.0;
  }
  // Edge i of a polygon runs from vertex i to vertex i + 1 (a point is one
  // zero-length edge, a segment one edge).
  auto edges = [](const std::vector<Eigen::Vector2d>& poly) {
    return poly.size() <= 2 ? size_t{1} : poly.size();
  };
  auto vertex = [](const std::vector<Eigen::Vector2d>& poly, size_t i) {
    return poly[i % poly.size()];
  };
  double best = std::numeric_limits<double>::infinity();
  for (size_t i = 0; i < edges(a); ++i) {
    const Eigen::Vector2d a0 = vertex(a, i), a1 = vertex(a, i + 1);
    for (size_t j = 0; j < edges(b); ++j) {
      const Eigen::Vector2d b0 = vertex(b, j), b1 = vertex(b, j + 1);
      if (SegmentsIntersect(a0, a1, b0, b1)) return 0.0;
      best = std::min({best, PointSegmentDistance(a0, b0, b1),
                       PointSegmentDistance(b0, a0, a1)});
    }
  }
  return best;
}

std::vector<size_t> SelectTablePatches(
    const std::vector<std::vector<Eigen::Vector2d>>& hulls,
    const std::vector<long>& weights, double min_share, double max_gap_m) {
  std::vector<size_t> order(std::min(hulls.size(), weights.size()));
  std::iota(order.begin(), order.end(), size_t{0});
  if (order.empty()) return {};
  std::stable_sort(order.begin(), order.end(),
                   [&](size_t x, size_t y) { return weights[x] > weights[y]; });
  std::vector<size_t> chosen{order[0]};
  const double min_weight = min_share * static_cast<double>(weights[order[0]]);
  std::vector<Eigen::Vector2d> united = hulls[order[0]];
  std::vector<char> taken(hulls.size(), 0);
  taken[order[0]] = 1;
  for (bool grew = true; grew;) {
    grew = false;
    for (size_t k = 1; k < order.size(); ++k) {
      const size_t i = order[k];
      if (taken[i] || static_cast<double>(weights[i]) < min_weight) continue;
      if (ConvexDistance(united, hulls[i]) > max_gap_m) continue;
      taken[i] = 1;
      chosen.push_back(i);
      united.insert(united.end(), hulls[i].begin(), hulls[i].end());
      united = ConvexHull(std::move(united));
      grew = true;
    }
  }
  return chosen;
}

DepthNoise FitPlaneNoise(const Cloud& scene, const Eigen::Vector4f& plane,
                         float band_m, float max_range_m, int stride) {
  DepthNoise model;
  if (stride < 1) stride = 1;
  std::vector<std::pair<float, float>> zr;  // (depth, signed distance)
  zr.reserve(scene.size() / static_cast<size_t>(stride) + 1);
  for (size_t i = 0; i < scene.size(); i += static_cast<size_t>(stride)) {
    const Point& p = scene.points[i];
    if (!Finite(p)) {
      continue;
    }
    const float range = std::sqrt(p.x * p.x + p.y * p.y + p.z * p.z);
    if (!(range <= max_range_m)) continue;
    const float d = plane[0] * p.x + plane[1] * p.y + plane[2] * p.z + plane[3];
    if (std::abs(d) > band_m) continue;
    // Noise acts along the viewing ray; the plane sees its normal share.
    const float along =
        std::abs(plane[0] * p.x + plane[1] * p.y + plane[2] * p.z) / range;
    if (!(along >= kMinRayNormalCos)) continue;
    zr.emplace_back(range, d / along);
  }
  if (zr.size() < static_cast<size_t>(kMinNoiseSamples)) return model;
  // Equal-count bins in range order: partitioning at each bin boundary
  // gives every bin the elements a full sort would (it only needs which
  // bin, not the order inside one), in ~4.5 n instead of n log n.
  const auto by_range = [](const auto& l, const auto& r) {
    return l.first < r.first;
  };
  const size_t per_bin = zr.size() / kNoiseBins;
  for (int b = 1; b < kNoiseBins; ++b) {
    const auto from =
        zr.begin() + static_cast<std::ptrdiff_t>((b - 1) * per_bin);
    std::nth_element(from,
                     zr.begin() + static_cast<std::ptrdiff_t>(b * per_bin),
                     zr.end(), by_range);
  }
  // Per bin: mean z^2 and robust sigma; then weighted least squares of
  // sigma = a + b z^2 (equal-count bins, so equal weights).
  std::vector<double> x2;
  std::vector<double> sig;
  for (int b = 0; b < kNoiseBins; ++b) {
    const size_t lo = static_cast<size_t>(b) * per_bin;
    const size_t hi = b + 1 == kNoiseBins ? zr.size() : lo + per_bin;
    std::vector<float> r;
    r.reserve(hi - lo);
    double z2 = 0.0;
    for (size_t i = lo; i < hi; ++i) {
      r.push_back(zr[i].second);
      z2 += static_cast<double>(zr[i].first) * zr[i].first;
    }
    x2.push_back(z2 / static_cast<double>(hi - lo));
    sig.push_back(RobustSigma(std::move(r)));
  }
  const double n = static_cast<double>(x2.size());
  const double mx = std::accumulate(x2.begin(), x2.end(), 0.0) / n;
  const double my = std::accumulate(sig.begin(), sig.end(), 0.0) / n;
  double sxx = 0.0;
  double sxy = 0.0;
  for (size_t i = 0; i < x2.size(); ++i) {
    sxx += (x2[i] - mx) * (x2[i] - mx);
    sxy += (x2[i] - mx) * (sig[i] - my);
  }
  double b = sxx > 1e-12 ? sxy / sxx : 0.0;
  double a = my - b * mx;
  if (b < 0.0) {  // noise cannot shrink with range: a constant model
    b = 0.0;
    a = my;
  }
  if (a < 0.0) {  // through the origin instead
    double s2 = 0.0;
    double s = 0.0;
    for (size_t i = 0; i < x2.size(); ++i) {
      s2 += x2[i] * x2[i];
      s += x2[i] * sig[i];
    }
    a = 0.0;
    b = s2 > 0.0 ? s / s2 : 0.0;
  }
  model.base_m = static_cast<float>(a);
  model.quadratic_per_m = static_cast<float>(b);
  model.samples = static_cast<int>(zr.size());
  return model;
}

namespace {

// Mean of the finite points; count (may be null) gets their number.
// nullopt when there is none.
std::optional<Eigen::Vector3d> FiniteCentroid(const Cloud& cloud,
                                              size_t* count = nullptr) {
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  size_t k = 0;
  for (const Point& p : cloud.points) {
    if (!Finite(p)) continue;
    c += p.getVector3fMap().cast<double>();
    ++k;
  }
  if (count != nullptr) *count = k;
  if (k == 0) return std::nullopt;
  return c / static_cast<double>(k);
}

// The horizontal line of sight from the sensor (the origin) to a point, in
// the plane of normal n, and the lateral axis across it (unit vectors).
// nullopt when the point lies on the normal through the sensor.
// distance is the point's distance from the sensor along the line of sight.
struct Sight {
  Eigen::Vector3d ahead;
  Eigen::Vector3d across;
  double distance = 0.0;
};
std::optional<Sight> SightTo(const Eigen::Vector3d& c,
                             const Eigen::Vector3f& n) {
  const Eigen::Vector3d nd = n.cast<double>().normalized();
  const Eigen::Vector3d ahead = c - c.dot(nd) * nd;
  Sight s;
  s.distance = ahead.norm();
  if (!(s.distance > 1e-9)) return std::nullopt;
  s.ahead = ahead / s.distance;
  s.across = nd.cross(s.ahead);
  return s;
}

// Extent of a cluster's finite points along `across`: [lo, hi] in metres,
// {0, 0} when it has none.
std::pair<double, double> Extent(const Cloud& cloud,
                                 const Eigen::Vector3d& across) {
  double lo = std::numeric_limits<double>::infinity(), hi = -lo;
  for (const Point& p : cloud.points) {
    if (!Finite(p)) continue;
    const double t = across.dot(p.getVector3fMap().cast<double>());
    lo = std::min(lo, t);
    hi = std::max(hi, t);
  }
  if (!(lo <= hi)) return {0.0, 0.0};
  return {lo, hi};
}

// ConcavityTowardSensor for a cluster of `count` finite points whose line
// of sight is `sight`.
double Concavity(const Cloud& cloud, size_t count, const Sight& sight) {
  if (count < 9) return 0.0;
  const auto [lo, hi] = Extent(cloud, sight.across);
  const double width = hi - lo;
  if (!(width > 0.0)) return 0.0;
  double sum[3] = {0, 0, 0};
  size_t num[3] = {0, 0, 0};
  for (const Point& p : cloud.points) {
    if (!Finite(p)) continue;
    const Eigen::Vector3d q = p.getVector3fMap().cast<double>();
    const int third = std::clamp(
        static_cast<int>(3.0 * (sight.across.dot(q) - lo) / width), 0, 2);
    sum[third] += sight.ahead.dot(q);
    ++num[third];
  }
  if (num[0] == 0 || num[1] == 0 || num[2] == 0) return 0.0;
  const double middle = sum[1] / num[1];
  const double sides = 0.5 * (sum[0] / num[0] + sum[2] / num[2]);
  return (middle - sides) / width;
}

}  // namespace

double ConcavityTowardSensor(const Cloud& cloud, const Eigen::Vector3f& n) {
  size_t count = 0;
  const std::optional<Eigen::Vector3d> c = FiniteCentroid(cloud, &count);
  if (!c) return 0.0;
  const std::optional<Sight> sight = SightTo(*c, n);
  return sight ? Concavity(cloud, count, *sight) : 0.0;
}

std::vector<ObjectCluster> MergeFootprintOverlaps(
    std::vector<ObjectCluster> objects, const Eigen::Vector4f& plane,
    float min_overlap, const HalvesRule& halves, const Fragments& fragments,
    std::size_t threads) {
  const size_t first_fragment = std::min(fragments.first, objects.size());
  auto without_fragments = [&] {
    objects.resize(first_fragment);
    return std::move(objects);
  };
  Eigen::Vector3f n = plane.head<3>();
  if (!(n.norm() > 0.0f) || objects.size() < 2) return without_fragments();
  const float offset = plane[3] / n.norm();
  n.normalize();
  // Named copies: a lambda may not capture structured bindings in C++17.
  const auto axes = PlaneAxes(n);
  const auto& u = axes.first;
  const auto& v = axes.second;
  const std::size_t k = objects.size();
  std::vector<std::vector<Eigen::Vector2d>> hulls(k);
  std::vector<double> areas(k), majors(k), tops(k), ahead(k), concavity(k);
  std::vector<std::optional<Sight>> sights(k);
  // Each cluster's figures land in its own slots, so any number of threads
  // gives the one-thread result.
  ParallelFor(
      k, threads,
      [&](std::size_t i) {
        const ObjectCluster& o = objects[i];
        hulls[i] = o.cloud ? Footprint(*o.cloud, u, v)
                           : std::vector<Eigen::Vector2d>{};
        areas[i] = PolygonArea(hulls[i]);
        majors[i] = MinAreaRect(hulls[i]).major;
        double top = 0.0;
        if (o.cloud) {
          for (const Point& p : o.cloud->points) {
            if (Finite(p)) {
              top = std::max(top, double(n.dot(p.getVector3fMap()) + offset));
            }
          }
        }
        tops[i] = top;
        // Range along the horizontal line of sight to the centroid, and how
        // hollow the cluster looks from the sensor.
        size_t count = 0;
        const std::optional<Eigen::Vector3d> c =
            o.cloud ? FiniteCentroid(*o.cloud, &count) : std::nullopt;
        sights[i] = c ? SightTo(*c, n) : std::nullopt;
        // (Without a sight line the cluster is not concave and never merges
        // as a half, so its distance does not matter.)
        ahead[i] = sights[i] ? sights[i]->distance : 0.0;
        concavity[i] = sights[i] && halves.touch_gap_m > 0.0f
                           ? Concavity(*o.cloud, count, *sights[i])
                           : 0.0;
        return true;
      },
      [] { return false; });
  // Two halves of one footprint (see HalvesRule): close, as tall, and
  // together no longer than the longer alone.
  auto halves_of_one = [&](size_t i, size_t j) {
    if (!(halves.touch_gap_m > 0.0f) || hulls[i].empty() || hulls[j].empty()) {
      return false;
    }
    // The farther one must be the inside of a hollow object: concave as
    // the sensor sees it (a second object's front wall is convex).
    const size_t far = ahead[i] > ahead[j] ? i : j;
    const size_t front = far == i ? j : i;
    if (concavity[far] < halves.min_concavity ||
        concavity[front] > -halves.front_concavity ||
        concavity[far] - concavity[front] < halves.min_contrast) {
      return false;
    }
    const double top = std::max(tops[i], tops[j]);
    if (std::abs(tops[i] - tops[j]) >
        std::max(double(halves.top_tolerance_m), halves.top_share * top)) {
      return false;
    }
    const double distance = ConvexDistance(hulls[i], hulls[j]);
    // Both measured along and across the front wall's line of sight (which
    // exists: it passed the concavity).
    const Eigen::Vector3d& lateral = sights[front]->across;
    const auto [lo_n, hi_n] = Extent(*objects[front].cloud, lateral);
    const auto [lo_f, hi_f] = Extent(*objects[far].cloud, lateral);
    // Coincident silhouettes: the narrower half lies across the sight line
    // within the wider one (both walls end at the object's silhouette) and
    // is not much narrower, their tops agree, the two together are at most
    // max_depth_ratio times as deep along the sight line as they are wide,
    // and they are closer than max_gap_ratio of that width.
    const double wide = std::max(hi_n - lo_n, hi_f - lo_f);
    if (halves.max_depth_ratio > 0.0f && wide > 0.0) {
      const double across_union = std::max(hi_n, hi_f) - std::min(lo_n, lo_f);
      const auto [da_n, db_n] =
          Extent(*objects[front].cloud, sights[front]->ahead);
      const auto [da_f, db_f] =
          Extent(*objects[far].cloud, sights[front]->ahead);
      const double depth = std::max(db_n, db_f) - std::min(da_n, da_f);
      const double narrow = std::min(hi_n - lo_n, hi_f - lo_f);
      const double taller = std::max(tops[i], tops[j]);
      if (across_union <= (1.0 + halves.max_silhouette_excess) * wide &&
          narrow >= halves.min_silhouette_width_ratio * wide &&
          std::abs(tops[i] - tops[j]) <= halves.silhouette_top_share * taller &&
          depth <= halves.max_depth_ratio * wide &&
          distance <= halves.max_gap_ratio * wide) {
        return true;
      }
    }
    const double gap =
        std::max(double(halves.touch_gap_m),
                 halves.gap_share * std::min(majors[i], majors[j]));
    if (distance > gap) return false;
    std::vector<Eigen::Vector2d> both = hulls[i];
    both.insert(both.end(), hulls[j].begin(), hulls[j].end());
    const double longest = std::max(majors[i], majors[j]);
    if (MinAreaRect(ConvexHull(std::move(both))).major >
        halves.max_growth * longest) {
      return false;
    }
    // The inside of the back wall lies between the ends of the front wall
    // as the sensor sees them, but for a handle.
    const double shorter = std::min(hi_n - lo_n, hi_f - lo_f);
    const double shared = std::min(hi_n, hi_f) - std::max(lo_n, lo_f);
    return shorter > 0.0 && shared >= halves.min_across_overlap * shorter;
  };
  // Union-find over overlapping pairs; O(k^2) with k <= a few dozen.
  std::vector<int> parent(objects.size());
  std::iota(parent.begin(), parent.end(), 0);
  auto find = [&](int i) { return internal::FindRoot(parent, i); };
  bool merged_any = false;
  for (size_t i = 0; i < objects.size(); ++i) {
    for (size_t j = i + 1; j < objects.size(); ++j) {
      const double smaller = std::min(areas[i], areas[j]);
      if (!(smaller > 0.0)) continue;
      const double inter = ConvexIntersectionArea(hulls[i], hulls[j]);
      if (inter >= min_overlap * smaller || halves_of_one(i, j)) {
        parent[find(static_cast<int>(j))] = find(static_cast<int>(i));
        merged_any = true;
      }
    }
  }
  if (!merged_any) return without_fragments();
  std::vector<std::vector<size_t>> groups;
  std::vector<int> group_of(objects.size(), -1);
  for (size_t i = 0; i < objects.size(); ++i) {
    const int root = find(static_cast<int>(i));
    if (group_of[root] < 0) {
      group_of[root] = static_cast<int>(groups.size());
      groups.emplace_back();
    }
    groups[static_cast<size_t>(group_of[root])].push_back(i);
  }
  std::vector<ObjectCluster> out;
  std::vector<std::pair<int, const Point*>> order;
  for (const std::vector<size_t>& members : groups) {
    // Members are in index order: the first tells whether the group holds
    // a cluster of full size.
    if (members.front() >= first_fragment) {
      size_t points = 0;
      for (const size_t i : members) points += objects[i].indices.size();
      if (members.size() == 1 || points < fragments.min_group_points) continue;
    }
    if (members.size() == 1) {
      out.push_back(std::move(objects[members[0]]));
      continue;
    }
    // Points in index order, so that a merged cluster looks exactly as if
    // it had been found whole.
    order.clear();
    for (const size_t i : members) {
      const ObjectCluster& src = objects[i];
      const size_t m = std::min(src.indices.size(),
                                src.cloud ? src.cloud->size() : size_t{0});
      for (size_t t = 0; t < m; ++t) {
        order.emplace_back(src.indices[t], &src.cloud->points[t]);
      }
    }
    std::sort(order.begin(), order.end(),
              [](const auto& l, const auto& r) { return l.first < r.first; });
    ObjectCluster dst;
    dst.cloud.reset(new Cloud);
    if (const Cloud::Ptr& first = objects[members[0]].cloud) {
      dst.cloud->header = first->header;
      dst.cloud->sensor_origin_ = first->sensor_origin_;
      dst.cloud->sensor_orientation_ = first->sensor_orientation_;
    }
    dst.indices.reserve(order.size());
    dst.cloud->points.reserve(order.size());
    for (const auto& [index, point] : order) {
      dst.indices.push_back(index);
      dst.cloud->points.push_back(*point);
    }
    dst.cloud->width = static_cast<uint32_t>(dst.cloud->points.size());
    dst.cloud->height = 1;
    dst.cloud->is_dense = true;
    out.push_back(std::move(dst));
  }
  std::stable_sort(out.begin(), out.end(),
                   [](const ObjectCluster& l, const ObjectCluster& r) {
                     return l.indices.size() > r.indices.size();
                   });
  return out;
}

ObjectCluster ClusterFromIndices(const Cloud& scene, std::vector<int> indices) {
  std::sort(indices.begin(), indices.end());
  ObjectCluster c;
  c.cloud.reset(new Cloud);
  c.cloud->reserve(indices.size());
  for (int i : indices) {
    const Point& p = scene[i];
    if (std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z)) {
      c.cloud->push_back(p);
    }
  }
  c.indices = std::move(indices);
  return c;
}

}  // namespace internal
}  // namespace mugshot
