#include "occlusion_join.h"

#include <Eigen/Core>
#include <algorithm>
#include <climits>
#include <cmath>
#include <numeric>

#include "scene_refine.h"
#include "union_find.h"

namespace mugshot {
namespace internal {
namespace {

bool Finite(const Point& p) {
  return std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z);
}

// A cluster's extent along one image line (row or column).
struct Span {
  int lo = INT_MAX, hi = -1;
  bool empty() const { return hi < 0; }
};

struct Frame {
  const Cloud& scene;
  int w, h;
  std::vector<int> label;  // cluster per pixel, -1 none
  // Pixel at position `pos` of line `line`, along rows or columns.
  int At(bool rows, int line, int pos) const {
    return rows ? line * w + pos : pos * w + line;
  }
};

// The point `inset` pixels inside a part's edge (moving away from the gap
// by `dir`), or the nearest finite one up to 3 pixels further in.
const Point* Inside(const Frame& f, bool rows, int line, int edge, int dir,
                    int inset, int limit_lo, int limit_hi) {
  for (int k = inset; k < inset + 4; ++k) {
    const int pos = edge - dir * k;
    if (pos < limit_lo || pos > limit_hi) return nullptr;
    const Point& p = f.scene[f.At(rows, line, pos)];
    if (Finite(p)) return &p;
  }
  return nullptr;
}

// Whether part `from` (its edge point and a point farther inside, k px
// apart) extrapolates to `to`'s edge point across `pixels` pixels.
bool Continues(const Point& edge, const Point& inner, int k, const Point& to,
               int pixels, const OcclusionRule& rule) {
  const Eigen::Vector3f e = edge.getVector3fMap(), i = inner.getVector3fMap();
  const Eigen::Vector3f t = to.getVector3fMap();
  const Eigen::Vector3f predicted = e + (e - i) * (static_cast<float>(pixels) / k);
  const float tolerance = rule.continuity_m + rule.continuity_share * (t - e).norm();
  return (predicted - t).norm() <= tolerance;
}

struct Verdict {
  int shared = 0, explained = 0, continuous = 0;
};

Verdict Judge(const Frame& f, bool rows,
              const std::vector<Span>& sa, const std::vector<Span>& sb,
              const OcclusionRule& rule) {
  constexpr int kEdgeInset = 2, kSlopePx = 6;
  Verdict v;
  const int lines = rows ? f.h : f.w;
  for (int line = 0; line < lines; ++line) {
    const Span& x = sa[line];
    const Span& y = sb[line];
    if (x.empty() || y.empty()) continue;
    ++v.shared;
    const Span* left = &x;
    const Span* right = &y;
    if (y.hi < x.lo) std::swap(left, right);
    if (left->hi >= right->lo) continue;  // they overlap on this line
    const int gap = right->lo - left->hi - 1;
    if (gap < 1 || gap > rule.max_gap_px) continue;
    const Point* le = Inside(f, rows, line, left->hi, +1, kEdgeInset, left->lo, left->hi);
    const Point* re = Inside(f, rows, line, right->lo, -1, kEdgeInset, right->lo, right->hi);
    if (!le || !re) continue;
    const float front = std::min(le->z, re->z) - rule.min_occluder_margin_m;
    const int la = f.label[f.At(rows, line, left->hi)];
    const int ra = f.label[f.At(rows, line, right->lo)];
    int occluder = 0, missing = 0;
    for (int pos = left->hi + 1; pos < right->lo; ++pos) {
      const int i = f.At(rows, line, pos);
      const Point& p = f.scene[i];
      if (!Finite(p)) {
        ++missing;
      } else if (f.label[i] >= 0 && f.label[i] != la && f.label[i] != ra &&
                 p.z < front) {
        ++occluder;
      }
    }
    if (occluder + missing < rule.min_explained_share * gap ||
        occluder < rule.min_occluder_share * gap) {
      continue;
    }
    ++v.explained;
    const Point* li = Inside(f, rows, line, left->hi, +1, kEdgeInset + kSlopePx,
                             left->lo, left->hi);
    const Point* ri = Inside(f, rows, line, right->lo, -1, kEdgeInset + kSlopePx,
                             right->lo, right->hi);
    const int across = right->lo - left->hi + 2 * kEdgeInset;
    if (li && ri && Continues(*le, *li, kSlopePx, *re, across, rule) &&
        Continues(*re, *ri, kSlopePx, *le, across, rule)) {
      ++v.continuous;
    }
  }
  return v;
}

bool Passes(const Verdict& v, const OcclusionRule& rule) {
  return v.explained >= rule.min_rows &&
         v.explained >= rule.min_row_share * v.shared &&
         v.continuous >= rule.min_continuous_share * v.explained;
}

struct Colour {
  double r = 0, g = 0, intensity = 0;
};

Colour MeanColour(const Cloud& scene, const std::vector<int>& idx) {
  double r = 0, g = 0, b = 0;
  int n = 0;
  for (int i : idx) {
    const Point& p = scene[i];
    if (!Finite(p)) continue;
    r += p.r;
    g += p.g;
    b += p.b;
    ++n;
  }
  Colour c;
  const double sum = r + g + b;
  if (n == 0 || sum <= 0) return c;
  c.r = r / sum;
  c.g = g / sum;
  c.intensity = sum / (3.0 * n);
  return c;
}

bool ColoursAgree(const Colour& a, const Colour& b, const OcclusionRule& rule) {
  if (std::abs(a.r - b.r) + std::abs(a.g - b.g) > rule.max_chroma_l1) return false;
  const double lo = std::min(a.intensity, b.intensity);
  const double hi = std::max(a.intensity, b.intensity);
  return lo > 0 ? hi / lo <= rule.max_intensity_ratio : hi == lo;
}

}  // namespace

std::vector<ObjectCluster> JoinOccludedParts(const Cloud& scene,
                                             std::vector<ObjectCluster> objects,
                                             const OcclusionRule& rule) {
  if (scene.height <= 1 || scene.width == 0 || objects.size() < 2) return objects;
  Frame f{scene, static_cast<int>(scene.width), static_cast<int>(scene.height),
          std::vector<int>(scene.size(), -1)};
  // Every cluster occludes; the largest are paired.
  for (std::size_t o = 0; o < objects.size(); ++o) {
    for (int i : objects[o].indices) f.label[i] = static_cast<int>(o);
  }
  std::vector<std::size_t> order(objects.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
    return objects[a].indices.size() > objects[b].indices.size();
  });
  const std::size_t k = std::min<std::size_t>(order.size(),
                                              static_cast<std::size_t>(std::max(0, rule.max_clusters)));
  std::vector<std::vector<Span>> rows(k, std::vector<Span>(f.h));
  std::vector<std::vector<Span>> cols(k, std::vector<Span>(f.w));
  std::vector<Colour> colour(k);
  for (std::size_t c = 0; c < k; ++c) {
    for (int i : objects[order[c]].indices) {
      const int u = i % f.w, v = i / f.w;
      Span& r = rows[c][v];
      r.lo = std::min(r.lo, u);
      r.hi = std::max(r.hi, u);
      Span& col = cols[c][u];
      col.lo = std::min(col.lo, v);
      col.hi = std::max(col.hi, v);
    }
    colour[c] = MeanColour(scene, objects[order[c]].indices);
  }
  std::vector<int> parent(k);
  std::iota(parent.begin(), parent.end(), 0);
  bool any = false;
  for (std::size_t a = 0; a < k; ++a) {
    for (std::size_t b = a + 1; b < k; ++b) {
      if (FindRoot(parent, static_cast<int>(a)) == FindRoot(parent, static_cast<int>(b))) continue;
      if (!ColoursAgree(colour[a], colour[b], rule)) continue;
      if (!Passes(Judge(f, true, rows[a], rows[b], rule), rule) &&
          !Passes(Judge(f, false, cols[a], cols[b], rule), rule)) {
        continue;
      }
      parent[FindRoot(parent, static_cast<int>(b))] = FindRoot(parent, static_cast<int>(a));
      any = true;
    }
  }
  if (!any) return objects;
  std::vector<ObjectCluster> out;
  std::vector<int> slot(k, -1);
  for (std::size_t c = 0; c < k; ++c) {
    const int r = FindRoot(parent, static_cast<int>(c));
    if (slot[r] < 0) {
      slot[r] = static_cast<int>(out.size());
      out.push_back(std::move(objects[order[c]]));
      continue;
    }
    ObjectCluster& into = out[slot[r]];
    const ObjectCluster& from = objects[order[c]];
    into.indices.insert(into.indices.end(), from.indices.begin(), from.indices.end());
    slot[c] = slot[r];
  }
  for (std::size_t c = k; c < order.size(); ++c) out.push_back(std::move(objects[order[c]]));
  for (ObjectCluster& o : out) {
    std::vector<int> indices = std::move(o.indices);
    o = ClusterFromIndices(scene, std::move(indices));
  }
  std::stable_sort(out.begin(), out.end(), [](const ObjectCluster& a, const ObjectCluster& b) {
    return a.indices.size() > b.indices.size();
  });
  return out;
}

}  // namespace internal
}  // namespace mugshot
