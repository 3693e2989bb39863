// The geometry stage's distances (see geometry_spread.h): depth noise,
// robust per-object spreads and the noise-normalised geometry distance.
#include "geometry_spread.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <vector>

namespace mugshot {
namespace internal {
namespace {

// Weights of height, major and minor in the geometry distance: height is the
// steadiest dimension (it does not change with yaw or self-occlusion).
constexpr float kGeometryWeights[3] = {2.0f, 1.0f, 1.0f};
// A footprint seen from one side is measured only as far as it is visible:
// a ball's visible footprint is r (1 + sin e) deep along the line of sight
// at elevation e, from r side-on to 2r from above. Two views of one object
// from unknown elevations then differ by about this share of the extent
// (the spread of a uniform r..2r, times sqrt 2 for the pair); the height
// above the plane is seen from every elevation.
constexpr float kFootprintVisibilityShare = 0.2f;

// Depth noise (mm, one sigma) of a Kinect-class sensor at range_m metres:
// 1.2 mm + 1.9 mm/m^2 * (z - 0.4 m)^2, the floor below 0.4 m.
float NoiseMm(float range_m) {
  const float z = std::max(range_m, 0.4f) - 0.4f;
  return 1.2f + 1.9f * z * z;
}

// Median of v (reordered); 0 for an empty v.
float MedianOf(std::vector<float>* v) {
  if (v->empty()) return 0.0f;
  const std::size_t n = v->size(), mid = n / 2;
  std::nth_element(v->begin(), v->begin() + mid, v->end());
  const float upper = (*v)[mid];
  if (n % 2 == 1) return upper;
  const float lower = *std::max_element(v->begin(), v->begin() + mid);
  return 0.5f * (lower + upper);
}

// 1.4826 x b_n x the median absolute deviation from the median: the
// standard deviation of a normal sample, but not inflated by a minority of
// views measured on something else. Real training sets hold such views: two of
// vfh-kitchen's 70 clusters are a box next to the object, and one of them
// tripled the height spread of its object (15 mm against 3 mm), so that a
// partial view of a 55 mm lower bowl fitted it within 4 sigma. b_n is
// the small-sample correction of Croux and Rousseeuw (1992): the MAD of a
// few values underestimates (of three it is the smaller gap next to the
// median), by 1.50 x at n = 3 and still 1.11 x at n = 9. Zero for fewer
// than two values. v is overwritten.
float RobustSpreadMm(std::vector<float>* v, float median) {
  const std::size_t n = v->size();
  if (n < 2) return 0.0f;
  static constexpr float kSmallSample[] = {1.196f, 1.495f, 1.363f, 1.206f,
                                           1.200f, 1.140f, 1.129f, 1.107f};
  const float b = n <= 9
                      ? kSmallSample[n - 2]
                      : static_cast<float>(n) / (static_cast<float>(n) - 0.8f);
  for (float& x : *v) x = std::fabs(x - median);
  return 1.4826f * b * MedianOf(v);
}

// A stored view further than this many sigma from its object's median in
// some dimension is an outlier of that object (the modified z-score bound of
// Iglewicz and Hoaglin): the unknown-rejection thresholds are not taken from
// such views (see Calibrate). Only objects of at least kMinViewsForOutliers
// views have outliers: the median of fewer does not say which one is off.
constexpr float kOutlierSigmas = 3.5f;
constexpr std::size_t kMinViewsForOutliers = 5;

// Height, major and minor of g in millimetres, the unit of Spread.
std::array<float, 3> GeometryMm(const Geometry& g) {
  return {1000.0f * g.height_m, 1000.0f * g.major_m, 1000.0f * g.minor_m};
}

}  // namespace

SpreadTable BuildSpreadTable(const ModelStore& store) {
  const auto& views = store.views;
  const auto& by_object = store.by_object;
  SpreadTable t;
  t.objects.reserve(by_object.size());
  std::vector<float> v[3];
  for (const auto& [object, ids] : by_object) {
    for (auto& d : v) d.clear();
    for (int64_t id : ids) {
      const std::array<float, 3> mm =
          GeometryMm(views.at(id).descriptor.geometry);
      for (int d = 0; d < 3; ++d) v[d].push_back(mm[d]);
    }
    Spread sp;
    sp.views = ids.size();
    for (int d = 0; d < 3; ++d) {
      sp.median_mm[d] = MedianOf(&v[d]);
      sp.mm[d] = RobustSpreadMm(&v[d], sp.median_mm[d]);
    }
    t.objects.emplace(object, sp);
  }
  return t;
}

void FillGeometry(const ViewDescriptor& q, const ModelSet::View& m,
                  const SpreadTable& spreads, Candidate* c) {
  const Geometry& gq = q.geometry;
  const Geometry& gm = m.descriptor.geometry;
  const float diff[3] = {1000.0f * (gq.height_m - gm.height_m),
                         1000.0f * (gq.major_m - gm.major_m),
                         1000.0f * (gq.minor_m - gm.minor_m)};
  c->height_diff_mm = diff[0];
  c->major_diff_mm = diff[1];
  c->minor_diff_mm = diff[2];
  // Heights measured above a plane and along camera -y are not comparable.
  if (gq.plane_known != gm.plane_known) {
    c->geometry_distance = 0.0f;
    return;
  }
  const float nq = NoiseMm(q.range_m);
  const float nm = NoiseMm(m.descriptor.range_m);
  const Spread& sp = spreads.objects.at(m.object);
  double num = 0.0, den = 0.0;
  const float extent[3] = {0.0f, 1000.0f * std::max(gq.major_m, gm.major_m),
                           1000.0f * std::max(gq.minor_m, gm.minor_m)};
  for (int d = 0; d < 3; ++d) {
    const double hidden =
        gq.plane_known ? kFootprintVisibilityShare * extent[d] : 0.0;
    const double var =
        nq * nq + nm * nm + sp.mm[d] * sp.mm[d] + hidden * hidden;
    num += kGeometryWeights[d] * diff[d] * diff[d] / var;
    den += kGeometryWeights[d];
  }
  c->geometry_distance = static_cast<float>(std::sqrt(num / den));
}

bool IsGeometryOutlier(const ModelSet::View& m, const SpreadTable& spreads) {
  const Spread& sp = spreads.objects.at(m.object);
  if (sp.views < kMinViewsForOutliers) return false;
  const float noise = NoiseMm(m.descriptor.range_m);
  const std::array<float, 3> x = GeometryMm(m.descriptor.geometry);
  for (int d = 0; d < 3; ++d) {
    const float sigma = std::sqrt(noise * noise + sp.mm[d] * sp.mm[d]);
    if (std::fabs(x[d] - sp.median_mm[d]) > kOutlierSigmas * sigma) {
      return true;
    }
  }
  return false;
}

float HeightSigmaMm(const ViewDescriptor& q, const ModelSet::View& m,
                    const SpreadTable& spreads) {
  const float nq = NoiseMm(q.range_m);
  const float nm = NoiseMm(m.descriptor.range_m);
  const float sp = spreads.objects.at(m.object).mm[0];
  return std::sqrt(nq * nq + nm * nm + sp * sp);
}

}  // namespace internal
}  // namespace mugshot
