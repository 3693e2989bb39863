// The meta-classifier: VFH kNN -> geometry -> colour, with every stage's
// distance normalised by a scale measured on the model set itself.
//
// Scoring of a candidate view c for a query q (lower is better):
//   score = d_vfh / s_vfh                      (all stage settings)
//         + d_geo / s_geo                      (vfh+geometry and up)
//         + d_col / s_col                      (vfh+geometry+color)
// d_geo: sqrt(sum_i w_i (diff_i / sigma_i)^2 / sum_i w_i) over height, major,
//   minor with w = 2, 1, 1 (height is the steadiest dimension: it does not
//   change with yaw or self-occlusion). sigma_i^2 = noise(z_q)^2 +
//   noise(z_c)^2 + spread_i(object of c)^2, noise(z) = 1.2 mm + 1.9 mm/m^2 *
//   (z - 0.4 m)^2 (Kinect-class depth noise at range z), spread_i = robust
//   spread (1.4826 x median absolute deviation, see RobustSpreadMm) of
//   dimension i over that object's stored views.
// d_col: mean over the three colour blocks of -ln(BC) (BC = Bhattacharyya
//   coefficient), capped at kMaxColorDistance. Neutral when either side has
//   no colour (see ColorTerm).
// s_*: median, over the stored views v, of the stage distance between v and
//   the same-object view nearest to v in VFH (what a new view of a known
//   object typically scores), floored (see Calibrate).
// The label is the object of the best-scoring candidate (= the object whose
// best candidate scores lowest).
#include "mugshot/core/classifier.h"

#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <map>
#include <memory>
#include <mutex>
#include <numeric>
#include <optional>
#include <random>
#include <shared_mutex>
#include <string>
#include <string_view>
#include <tuple>
#include <unordered_map>
#include <utility>

#include "index_kernels.h"
#include "mugshot/core/index.h"
#include "parallel.h"
#include "view_folds.h"

namespace mugshot {
namespace {

// Size of the VFH shortlist re-ranked by geometry and colour, in units of k.
constexpr std::size_t kShortlistFactor = 5;


constexpr float kMaxColorDistance = 6.9f;  // -ln(1e-3)
// Views used by the leave-one-out calibration at most (chosen with a fixed
// seed when there are more): keeps it at ~1e3 searches.
constexpr std::size_t kMaxCalibrationViews = 1000;
// Sampled views per calibration thread at least: smaller sets are not worth
// a thread.
constexpr std::size_t kCalibrationChunk = 128;
constexpr double kThresholdQuantile = 0.99;
constexpr double kThresholdMargin = 1.5;
// A geometry mismatch of up to 3 sigma is never grounds for rejection.
constexpr double kMinGeometryThreshold = 3.0;
// Below one sigma geometry differences are noise; normalising by a smaller
// scale would let sensor noise outvote VFH.
constexpr double kMinGeometryScale = 1.0;
constexpr double kMinColorScale = 0.02;
constexpr double kMinVfhScale = 1e-6;
constexpr float kGeometryWeights[3] = {2.0f, 1.0f, 1.0f};
// A footprint seen from one side is measured only as far as it is visible:
// a ball's visible footprint is r (1 + sin e) deep along the line of sight
// at elevation e, from r side-on to 2r from above. Two views of one object
// from unknown elevations then differ by about this share of the extent
// (the spread of a uniform r..2r, times sqrt 2 for the pair); the height
// above the plane is seen from every elevation.
constexpr float kFootprintVisibilityShare = 0.2f;

float NoiseMm(float range_m) {
  const float z = std::max(range_m, 0.4f) - 0.4f;
  return 1.2f + 1.9f * z * z;
}

struct Spread {
  float mm[3] = {0.0f, 0.0f, 0.0f};  // of height, major, minor
  float median_mm[3] = {0.0f, 0.0f, 0.0f};
  std::size_t views = 0;
};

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

// Per object, the robust spread (RobustSpreadMm) of each dimension over its
// stored views. Built once per model generation (BuildSpreadTable): a
// median needs every value, which running sums cannot give.
struct SpreadTable {
  std::unordered_map<std::string, Spread> objects;
};

// The viewpoint fold (internal::TwoFolds) of every stored view of an object
// that has folds (>= kMinViewsForFolds views uploaded as a sequence,
// internal::LooksLikeSequence); views of other objects are absent. Built once per model
// generation, like SpreadTable.
struct FoldTable {
  std::unordered_map<int64_t, uint8_t> fold;
};

// Height, major and minor of g in millimetres, the unit of Spread.
std::array<float, 3> GeometryMm(const Geometry& g) {
  return {1000.0f * g.height_m, 1000.0f * g.major_m, 1000.0f * g.minor_m};
}

// A table derived from the stored views (ColorTable, SpreadTable), built at
// most once per model generation and then shared read-only by every reader
// of that generation through the returned pointer, which stays valid after
// a change. Not thread-safe itself: ModelSet::Impl guards it with cache_mu.
template <typename T>
class PerGeneration {
 public:
  template <typename Build>
  std::shared_ptr<const T> Get(uint64_t generation, Build&& build) {
    if (!table_ || generation_ != generation) {
      table_ = std::make_shared<const T>(build());
      generation_ = generation;
    }
    return table_;
  }
  void Reset() { table_.reset(); }

 private:
  std::shared_ptr<const T> table_;
  uint64_t generation_ = 0;
};

// Colour distance; nullopt when it cannot be measured (no colour on a side or
// incompatible bin counts).
std::optional<float> ColorDistance(const ViewDescriptor& q,
                                   const ViewDescriptor& m) {
  if (q.color.empty() || m.color.empty() || q.color.size() != m.color.size()) {
    return std::nullopt;
  }
  const std::size_t bins = q.color.size() / 3;
  double sum = 0.0;
  for (int b = 0; b < 3; ++b) {
    float d = HistogramDistance(Metric::kBhattacharyya, q.color.data() + b * bins,
                                m.color.data() + b * bins, bins);
    if (!std::isfinite(d) || d > kMaxColorDistance) d = kMaxColorDistance;
    sum += std::max(0.0f, d);
  }
  return static_cast<float>(sum / 3.0);
}

struct Calibration {
  uint64_t generation = 0;
  double s_vfh = 1.0, s_geo = 1.0, s_col = 1.0;
  // Stage weights in [0, 1]: how often the stage prefers the right object
  // (see Calibrate). A stage that cannot tell objects apart on this
  // database (e.g. colour of uniformly grey objects) gets ~0.
  double w_geo = 1.0, w_col = 1.0;
  double t_vfh = std::numeric_limits<double>::infinity();
  double t_geo = std::numeric_limits<double>::infinity();
  double t_col = std::numeric_limits<double>::infinity();
  double t_score = std::numeric_limits<double>::infinity();
};

double Median(std::vector<double> v) {
  if (v.empty()) return std::numeric_limits<double>::quiet_NaN();
  const std::size_t mid = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + mid, v.end());
  return v[mid];
}

double Quantile(std::vector<double> v, double q) {
  if (v.empty()) return std::numeric_limits<double>::quiet_NaN();
  std::sort(v.begin(), v.end());
  const double pos = q * static_cast<double>(v.size() - 1);
  const std::size_t lo = static_cast<std::size_t>(std::floor(pos));
  const std::size_t hi = std::min(lo + 1, v.size() - 1);
  return v[lo] + (pos - lo) * (v[hi] - v[lo]);
}

bool UsesGeometry(Stages s) { return s != Stages::kVfh; }
bool UsesColor(Stages s) { return s == Stages::kVfhGeometryColor; }

}  // namespace

const char* StagesName(Stages s) {
  switch (s) {
    case Stages::kVfh:
      return "vfh";
    case Stages::kVfhGeometry:
      return "vfh+geometry";
    case Stages::kVfhGeometryColor:
      return "vfh+geometry+color";
  }
  return "vfh+geometry+color";
}

bool ParseStages(const std::string& name, Stages* out) {
  std::string lower(name);
  std::transform(lower.begin(), lower.end(), lower.begin(),
                 [](unsigned char c) { return std::tolower(c); });
  Stages s;
  if (lower == "vfh") {
    s = Stages::kVfh;
  } else if (lower == "vfh+geometry" || lower == "vfh+geo") {
    s = Stages::kVfhGeometry;
  } else if (lower == "vfh+geometry+color" || lower == "vfh+geometry+colour" ||
             lower == "vfh+geo+color" || lower == "all") {
    s = Stages::kVfhGeometryColor;
  } else {
    return false;
  }
  if (out != nullptr) *out = s;
  return true;
}

// sqrt of every stored colour histogram, per object, as contiguous rows, so
// that an object-level colour distance (the minimum over the object's views
// of ColorDistance) costs one dot product per view and block instead of
// 3 bins square roots and 3 logs. Built once per calibration, which asks
// for ~5 object-level distances per sampled view (O(views of the object)
// each: 100k views of 12 objects made that ~10^9 bin operations).
struct ColorTable {
  std::size_t bins = 0;  // per block; rows hold 3 * bins values
  // Members are grouped (nearest of evenly spaced seeds in sqrt space, then
  // the group mean as centre): rows of a group are contiguous, and per group
  // and block the radius max |sqrt(x_b) - c_b| bounds every member's
  // coefficient, BC_b(q, x) <= sqrt(q_b).c_b + |sqrt(q_b)| r_b (Cauchy-
  // Schwarz), hence its colour distance from below. ObjectColor visits the
  // groups by that bound and stops when no remaining member can be closer
  // than the best found (up to kColorBoundSlack), so its cost follows how
  // spread an object's colours are rather than how many views it has.
  struct Object {
    std::vector<int64_t> ids;
    std::vector<float> sqrt_rows;
    std::vector<float> centres;     // groups x (3 * bins)
    std::vector<float> radii;       // groups x 3
    std::vector<uint32_t> begin;    // groups + 1 offsets into ids
  };
  std::unordered_map<std::string, Object> objects;
};

// Distances within this of the best found are not searched further (so a
// near tie may resolve to the other view: a difference below 1e-5 nats).
constexpr double kColorBoundSlack = 1e-5;

// Groups o's rows (see ColorTable::Object); row = 3 * bins floats.
void GroupColorRows(std::size_t bins, ColorTable::Object* o) {
  using RowMatrixXf =
      Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  const std::size_t row = 3 * bins, n = o->ids.size();
  if (n == 0) return;
  const std::size_t m = std::clamp<std::size_t>(
      static_cast<std::size_t>(std::lround(std::sqrt(double(n) / 2.0))), 1,
      128);
  Eigen::Map<const RowMatrixXf> x(o->sqrt_rows.data(), n, row);
  RowMatrixXf seeds(m, row);
  for (std::size_t g = 0; g < m; ++g) seeds.row(g) = x.row(g * n / m);
  const Eigen::VectorXf half = 0.5f * seeds.rowwise().squaredNorm();
  std::vector<uint32_t> assign(n);
  constexpr std::size_t kBlock = 2048;
  for (std::size_t b = 0; b < n; b += kBlock) {
    const std::size_t len = std::min(kBlock, n - b);
    const Eigen::MatrixXf dots = x.middleRows(b, len) * seeds.transpose();
    for (std::size_t i = 0; i < len; ++i) {
      Eigen::Index best = 0;
      (half.transpose() - dots.row(i)).minCoeff(&best);
      assign[b + i] = static_cast<uint32_t>(best);
    }
  }
  // Counting sort by group (stable: ascending ids stay ascending).
  std::vector<uint32_t> count(m + 1, 0);
  for (uint32_t a : assign) ++count[a + 1];
  for (std::size_t g = 0; g < m; ++g) count[g + 1] += count[g];
  std::vector<uint32_t> pos(count.begin(), count.end() - 1);
  std::vector<int64_t> ids(n);
  std::vector<float> rows(n * row);
  for (std::size_t i = 0; i < n; ++i) {
    const uint32_t to = pos[assign[i]]++;
    ids[to] = o->ids[i];
    std::copy(&o->sqrt_rows[i * row], &o->sqrt_rows[(i + 1) * row],
              &rows[std::size_t(to) * row]);
  }
  o->ids = std::move(ids);
  o->sqrt_rows = std::move(rows);
  o->centres.clear();
  o->radii.clear();
  o->begin.clear();
  std::vector<double> c(row);
  for (std::size_t g = 0; g < m; ++g) {
    const uint32_t lo = count[g], hi = count[g + 1];
    if (lo == hi) continue;  // empty group: dropped
    std::fill(c.begin(), c.end(), 0.0);
    for (uint32_t i = lo; i < hi; ++i) {
      const float* r = &o->sqrt_rows[std::size_t(i) * row];
      for (std::size_t j = 0; j < row; ++j) c[j] += r[j];
    }
    o->begin.push_back(lo);
    for (std::size_t j = 0; j < row; ++j) {
      o->centres.push_back(static_cast<float>(c[j] / double(hi - lo)));
    }
    const float* cf = &o->centres[o->centres.size() - row];
    for (std::size_t b = 0; b < 3; ++b) {
      double r2 = 0.0;
      for (uint32_t i = lo; i < hi; ++i) {
        const float* r = &o->sqrt_rows[std::size_t(i) * row + b * bins];
        double d2 = 0.0;
        for (std::size_t j = 0; j < bins; ++j) {
          const double d = double(r[j]) - cf[b * bins + j];
          d2 += d * d;
        }
        r2 = std::max(r2, d2);
      }
      // Rounded up: the bound must hold for the stored float radius.
      o->radii.push_back(std::nextafter(static_cast<float>(std::sqrt(r2)),
                                        std::numeric_limits<float>::max()));
    }
  }
  o->begin.push_back(static_cast<uint32_t>(n));
}

struct ModelSet::Impl {
  // Writer preference over glibc's reader-preferring rwlock: writers hold
  // the turnstile while waiting for mu, readers pass through it first.
  mutable std::mutex turnstile;
  mutable std::shared_mutex mu;
  std::unordered_map<int64_t, View> views;
  std::map<std::string, std::vector<int64_t>> by_object;
  VfhIndex index{kVfhBins};
  // Bumped by every change; calibrations of older generations are stale.
  uint64_t generation = 1;

  // Calibration cache, keyed by (metric, stages, k). Guarded by cache_mu,
  // which is only ever taken while holding mu (shared or exclusive), so the
  // lock order is always mu -> cache_mu.
  mutable std::mutex cache_mu;
  mutable std::map<std::tuple<int, int, int>, Calibration> cache;
  // The colour table (guarded by cache_mu), shared by calibration and every
  // Classify until the next change: without it each Classify's ObjectColor
  // scanned every view of each candidate object.
  mutable PerGeneration<ColorTable> color_table;
  // The robust geometry spreads (guarded by cache_mu).
  mutable PerGeneration<SpreadTable> spread_table;
  // The views' viewpoint folds (guarded by cache_mu).
  mutable PerGeneration<FoldTable> fold_table;

  // Call with cache_mu held.
  std::shared_ptr<const FoldTable> FoldTableLocked() const {
    return fold_table.Get(generation, [this] { return BuildFoldTable(); });
  }

  FoldTable BuildFoldTable() const {
    FoldTable t;
    std::vector<float> rows, shown;
    for (const auto& [object, ids] : by_object) {
      if (ids.size() < internal::kMinViewsForFolds) continue;
      rows.clear();
      shown.clear();
      rows.reserve(ids.size() * kVfhBins);
      // The sequence test looks at everything a view shows (VFH and, when
      // every view has it, colour): a turntable of near-spheres changes
      // little in VFH from frame to frame or side to side, but its colour
      // follows the side in view.
      const std::size_t color = views.at(ids.front()).descriptor.color.size();
      bool complete = true;
      for (int64_t id : ids) {
        auto vfh = index.Descriptor(id);
        const std::vector<float>& c = views.at(id).descriptor.color;
        if (!vfh.ok() || c.size() != color) {
          complete = false;
          break;
        }
        rows.insert(rows.end(), vfh->begin(), vfh->end());
        shown.insert(shown.end(), vfh->begin(), vfh->end());
        shown.insert(shown.end(), c.begin(), c.end());
      }
      if (!complete ||
          !internal::LooksLikeSequence(shown, kVfhBins + color)) {
        continue;
      }
      const std::vector<uint8_t> folds = internal::TwoFolds(rows, kVfhBins);
      for (std::size_t i = 0; i < folds.size(); ++i) {
        t.fold.emplace(ids[i], folds[i]);
      }
    }
    return t;
  }

  // Call with cache_mu held.
  std::shared_ptr<const ColorTable> ColorTableLocked() const {
    return color_table.Get(generation, [this] { return BuildColorTable(); });
  }

  std::shared_ptr<const ColorTable> GetColorTable() const {
    std::lock_guard lock(cache_mu);
    return ColorTableLocked();
  }

  // Call with cache_mu held.
  std::shared_ptr<const SpreadTable> SpreadTableLocked() const {
    return spread_table.Get(generation, [this] { return BuildSpreadTable(); });
  }

  std::shared_ptr<const SpreadTable> GetSpreadTable() const {
    std::lock_guard lock(cache_mu);
    return SpreadTableLocked();
  }

  SpreadTable BuildSpreadTable() const {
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

  // Fills the geometry fields of c (query minus model).
  void FillGeometry(const ViewDescriptor& q, const View& m,
                    const SpreadTable& spreads, Candidate* c) const {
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
      const double hidden = gq.plane_known ? kFootprintVisibilityShare * extent[d] : 0.0;
      const double var =
          nq * nq + nm * nm + sp.mm[d] * sp.mm[d] + hidden * hidden;
      num += kGeometryWeights[d] * diff[d] * diff[d] / var;
      den += kGeometryWeights[d];
    }
    c->geometry_distance = static_cast<float>(std::sqrt(num / den));
  }

  // True when stored view m lies more than kOutlierSigmas from its object's
  // median in some dimension; sigma^2 = its depth noise^2 + the spread^2.
  bool IsGeometryOutlier(const View& m, const SpreadTable& spreads) const {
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

  // Height sigma (mm) used in FillGeometry, for explanations.
  float HeightSigmaMm(const ViewDescriptor& q, const View& m,
                      const SpreadTable& spreads) const {
    const float nq = NoiseMm(q.range_m);
    const float nm = NoiseMm(m.descriptor.range_m);
    const float sp = spreads.objects.at(m.object).mm[0];
    return std::sqrt(nq * nq + nm * nm + sp * sp);
  }

  ColorTable BuildColorTable() const {
    ColorTable t;
    for (const auto& [id, v] : views) {
      if (!v.descriptor.color.empty() && v.descriptor.color.size() % 3 == 0) {
        t.bins = v.descriptor.color.size() / 3;
        break;
      }
    }
    if (t.bins == 0) return t;
    for (const auto& [object, ids] : by_object) {
      ColorTable::Object& o = t.objects[object];
      for (int64_t id : ids) {
        const std::vector<float>& c = views.at(id).descriptor.color;
        if (c.size() != 3 * t.bins) continue;  // ColorDistance: nullopt
        o.ids.push_back(id);
        for (float x : c) o.sqrt_rows.push_back(std::sqrt(std::max(0.0f, x)));
      }
      GroupColorRows(t.bins, &o);
    }
    return t;
  }

  // min over the views of `object` that `visible` accepts (all when null) of
  // ColorDistance(q, view);
  // nullopt when none can be measured. With a table: for views whose three
  // block coefficients BC_b are all inside (2e-3, 0.9999), ColorDistance is
  // -ln(BC_0 BC_1 BC_2) / 3 (no cap, no clamp), so among them the minimum is
  // at the largest product; views near a cap or the clamp get the capped
  // formula from the same float coefficients. Groups whose lower bound is
  // not below the best distance found (minus kColorBoundSlack) are skipped
  // (see ColorTable::Object). Only the winner goes through ColorDistance, so
  // the result equals the plain loop's up to float rounding and the slack
  // in near ties.
  std::optional<float> ObjectColor(const ViewDescriptor& q,
                                   const std::string& object,
                                   const VfhIndex::Filter* visible,
                                   const ColorTable* table) const {
    std::optional<float> best;
    auto consider = [&](int64_t other) {
      auto d = ColorDistance(q, views.at(other).descriptor);
      if (d && (!best || *d < *best)) best = d;
    };
    const ColorTable::Object* o = nullptr;
    if (table && table->bins > 0 && q.color.size() == 3 * table->bins) {
      auto it = table->objects.find(object);
      if (it != table->objects.end()) o = &it->second;
    }
    if (!o) {
      for (int64_t other : by_object.at(object)) {
        if (visible && !(*visible)(other)) continue;
        consider(other);
      }
      return best;
    }
    const std::size_t bins = table->bins, row = 3 * bins;
    std::vector<float> qs(row);
    for (std::size_t i = 0; i < row; ++i) {
      qs[i] = std::sqrt(std::max(0.0f, q.color[i]));
    }
    double best_prod = -1.0;  // over the plain views
    int64_t best_prod_id = 0;
    double best_capped = std::numeric_limits<double>::infinity();
    int64_t best_capped_id = 0;
    // Per-block -ln term of ColorDistance, capped and clamped.
    auto term = [](double bc) {
      const double d = bc > 0.0 ? -std::log(bc) : kMaxColorDistance;
      return std::clamp(d, 0.0, double(kMaxColorDistance));
    };
    // Groups by their lower bound (see ColorTable::Object).
    const std::size_t groups = o->begin.size() - 1;
    double qn[3];
    for (std::size_t b = 0; b < 3; ++b) {
      qn[b] = Eigen::Map<const Eigen::VectorXf>(qs.data() + b * bins,
                                                Eigen::Index(bins))
                  .norm();
    }
    std::vector<std::pair<double, uint32_t>> order(groups);
    for (std::size_t g = 0; g < groups; ++g) {
      double lb = 0.0;
      for (std::size_t b = 0; b < 3; ++b) {
        const double ub =
            double(Eigen::Map<const Eigen::VectorXf>(
                       o->centres.data() + g * row + b * bins,
                       Eigen::Index(bins))
                       .dot(Eigen::Map<const Eigen::VectorXf>(
                           qs.data() + b * bins, Eigen::Index(bins)))) +
            qn[b] * o->radii[g * 3 + b];
        lb += term(std::min(1.0, ub));
      }
      order[g] = {lb / 3.0, static_cast<uint32_t>(g)};
    }
    std::sort(order.begin(), order.end());
    // Best distance so far (float coefficients, as compared below).
    double best_d = std::numeric_limits<double>::infinity();
    for (const auto& [lb, g] : order) {
      if (lb >= best_d - kColorBoundSlack) break;
      for (std::size_t r = o->begin[g]; r < o->begin[g + 1]; ++r) {
        if (lb >= best_d - kColorBoundSlack) break;
        if (visible && !(*visible)(o->ids[r])) continue;
        const float* x = o->sqrt_rows.data() + r * row;
        double bc[3];
        double prod = 1.0;
        bool plain = true;
        for (std::size_t b = 0; b < 3; ++b) {
          const Eigen::Index nb = static_cast<Eigen::Index>(bins);
          const float s =
              Eigen::Map<const Eigen::VectorXf>(x + b * bins, nb)
                  .dot(Eigen::Map<const Eigen::VectorXf>(qs.data() + b * bins,
                                                         nb));
          bc[b] = s;
          if (!(s > 2e-3f && s < 0.9999f)) plain = false;
          prod *= s;
        }
        if (plain) {
          if (prod > best_prod) {
            best_prod = prod;
            best_prod_id = o->ids[r];
            best_d = std::min(best_d, -std::log(prod) / 3.0);
          }
          continue;
        }
        double d = 0.0;
        for (double c : bc) d += term(c);
        d /= 3.0;
        if (d < best_capped) {
          best_capped = d;
          best_capped_id = o->ids[r];
          best_d = std::min(best_d, d);
        }
      }
    }
    const bool have_plain = best_prod >= 0.0;
    const bool have_capped = std::isfinite(best_capped);
    if (have_plain && have_capped) {
      // Compare both on the same (float-coefficient) scale, then evaluate
      // the winner exactly; near a tie evaluate both.
      const double d_plain = -std::log(best_prod) / 3.0;
      if (std::fabs(d_plain - best_capped) < 1e-4) {
        consider(best_prod_id);
        consider(best_capped_id);
      } else {
        consider(d_plain < best_capped ? best_prod_id : best_capped_id);
      }
    } else if (have_plain) {
      consider(best_prod_id);
    } else if (have_capped) {
      consider(best_capped_id);
    }
    return best;
  }

  // Candidates for q (best score first), all stage distances filled.
  // visible: the stored views q may be matched with (null = all); the
  // calibration leaves out q itself and its neighbours (see Calibrate).
  // spreads: the spread table (SpreadTable), required when opt.stages use
  // geometry. colors: optional precomputed colour table (see ColorTable).
  StatusOr<std::vector<Candidate>> Score(
      const ViewDescriptor& q, const ClassifyOptions& opt,
      const Calibration& cal, const VfhIndex::Filter* visible,
      const SpreadTable* spreads, const ColorTable* colors = nullptr,
      const std::vector<Neighbor>* known = nullptr) const {
    const std::size_t k = static_cast<std::size_t>(opt.k);
    const std::size_t pool = ShortlistSize(opt);
    // `known`: the caller's kNN of q (Calibrate's). The exact path orders
    // by (distance, id) whatever k is asked, so its first `pool` visible
    // views are the ones a filtered search of `pool` returns; when it holds
    // fewer (the calibration hides q's neighbours), that search is made.
    StatusOr<std::vector<Neighbor>> searched = std::vector<Neighbor>();
    if (known != nullptr && visible != nullptr &&
        known->size() < views.size()) {
      std::size_t shown = 0;
      for (const Neighbor& n : *known) shown += (*visible)(n.id) ? 1 : 0;
      if (shown < pool) known = nullptr;
    }
    if (known == nullptr) {
      searched = visible ? index.Search(q.vfh, pool, opt.metric, *visible)
                         : index.Search(q.vfh, pool, opt.metric);
      if (!searched.ok()) return searched.status();
      known = &*searched;
    }
    std::vector<Candidate> out;
    out.reserve(known->size());
    std::unordered_map<std::string, std::optional<float>> color_memo;
    for (const Neighbor& n : *known) {
      if (visible && !(*visible)(n.id)) continue;
      if (out.size() == pool) break;
      const View& m = views.at(n.id);
      Candidate c;
      c.view_id = n.id;
      c.label = m.object;
      c.vfh_distance = n.distance;
      double score = n.distance / cal.s_vfh;
      if (UsesGeometry(opt.stages)) {
        FillGeometry(q, m, *spreads, &c);
        score += cal.w_geo * c.geometry_distance / cal.s_geo;
      }
      if (UsesColor(opt.stages)) {
        // Colour is a property of the object more than of one view (a cow
        // mug's patches come and go with yaw): compare with the object's
        // closest-coloured view, computed once per object per query.
        auto memo = color_memo.find(m.object);
        if (memo == color_memo.end()) {
          memo = color_memo
                     .emplace(m.object, ObjectColor(q, m.object, visible,
                                                    colors))
                     .first;
        }
        auto cd = memo->second;
        if (cd) {
          c.color_distance = *cd;
          score += cal.w_col * *cd / cal.s_col;
        } else if (!q.color.empty()) {
          // The query has colour, the model has none: neither evidence for
          // nor against; charge what a typical same-object match costs.
          score += cal.w_col;
        }
      }
      c.score = static_cast<float>(score);
      out.push_back(std::move(c));
    }
    std::stable_sort(out.begin(), out.end(),
                     [](const Candidate& a, const Candidate& b) {
                       return a.score < b.score;
                     });
    if (out.size() > k) out.resize(k);
    return out;
  }

  // With geometry or colour on, the later stages re-rank a VFH shortlist
  // of kShortlistFactor * k views and keep the best k. VFH alone cannot
  // tell a small mug from a big one, so with few views per object the
  // right object is often not among the plain 10 nearest at all.
  static std::size_t ShortlistSize(const ClassifyOptions& opt) {
    const std::size_t k = static_cast<std::size_t>(opt.k);
    return opt.stages == Stages::kVfh ? k : k * kShortlistFactor;
  }

  // Scales and thresholds for (metric, stages, k); see classifier.h.
  Calibration Calibrate(const ClassifyOptions& opt) const {
    Calibration cal;
    cal.generation = generation;
    std::vector<int64_t> ids;
    ids.reserve(views.size());
    for (const auto& [id, v] : views) ids.push_back(id);
    std::sort(ids.begin(), ids.end());
    // The object of each view as a small integer, looked up by id: the
    // filtered searches below call their filter for every row they probe
    // (millions at 100k views), and a hash look-up plus a string compare per
    // row was a third of the cold start. Database ids are dense (SQLite
    // rowids), so a flat array by id - lo; a map when they are not.
    const int64_t lo_id = ids.empty() ? 0 : ids.front();
    const bool dense_ids =
        !ids.empty() && static_cast<uint64_t>(ids.back() - lo_id) <
                            4 * static_cast<uint64_t>(ids.size()) + 1024;
    std::vector<int32_t> object_dense;
    std::unordered_map<int64_t, int32_t> object_sparse;
    if (dense_ids) {
      object_dense.assign(static_cast<std::size_t>(ids.back() - lo_id) + 1, -1);
    } else {
      object_sparse.reserve(ids.size());
    }
    // Called with cache_mu held (GetCalibration).
    const std::shared_ptr<const FoldTable> fold_ptr = FoldTableLocked();
    // Each entry is 4 x object + (fold + 1), fold + 1 = 0 for an object
    // without folds: one look-up answers "same object?" and "same fold?".
    {
      int32_t next = 0;
      for (const auto& [object, members] : by_object) {
        for (int64_t id : members) {
          auto f = fold_ptr->fold.find(id);
          const int32_t code =
              4 * next + (f == fold_ptr->fold.end() ? 0 : 1 + f->second);
          if (dense_ids) {
            object_dense[static_cast<std::size_t>(id - lo_id)] = code;
          } else {
            object_sparse.emplace(id, code);
          }
        }
        ++next;
      }
    }
    auto code_of = [&](int64_t id) -> int32_t {
      if (dense_ids) {
        const uint64_t k = static_cast<uint64_t>(id - lo_id);
        return k < object_dense.size() ? object_dense[k] : -1;
      }
      auto it = object_sparse.find(id);
      return it == object_sparse.end() ? -1 : it->second;
    };
    auto object_of = [&](int64_t id) -> int32_t {
      const int32_t code = code_of(id);
      return code < 0 ? -1 : code / 4;
    };
    // What a calibration query `id` may be matched with: every other view
    // but, when its object has folds, those of its own fold. Consecutive
    // frames of a sequence are near copies of each other; calibrating on
    // them says how far the next frame lies, not how far a new viewpoint
    // of the object does, and every threshold came out too tight for the
    // latter (on the wrgbd look-alikes trained at one elevation, 130 of
    // 164 views of the other were "unknown").
    auto visible_for = [&](int64_t id) -> VfhIndex::Filter {
      const int32_t own = code_of(id);
      const bool folded = own >= 0 && own % 4 != 0;
      return [&code_of, id, own, folded](int64_t other) {
        return other != id && !(folded && code_of(other) == own);
      };
    };
    if (ids.size() > kMaxCalibrationViews) {
      std::mt19937 rng(0x6d756773);  // fixed: calibration is reproducible
      std::shuffle(ids.begin(), ids.end(), rng);
      ids.resize(kMaxCalibrationViews);
      std::sort(ids.begin(), ids.end());
    }

    // Called with cache_mu held (GetCalibration).
    const std::shared_ptr<const ColorTable> color_ptr = ColorTableLocked();
    const ColorTable& colors = *color_ptr;
    const std::shared_ptr<const SpreadTable> spread_ptr = SpreadTableLocked();
    const SpreadTable& spreads = *spread_ptr;

    // Scales: for every view, its VFH-nearest same-object view.
    std::vector<double> dv, dg, dc, d_any, geo_votes, col_votes;
    // 1 when the stage ranks the same-object view closer than the rival.
    auto Vote = [](double same, double rival) {
      return same < rival ? 1.0 : same == rival ? 0.5 : 0.0;
    };
    // 2 AUC - 1: 0 for a stage no better than chance, 1 for a perfect one.
    // Without any evidence (a single object) the stage keeps full weight.
    auto Weight = [](const std::vector<double>& votes) {
      if (votes.empty()) return 1.0;
      const double auc =
          std::accumulate(votes.begin(), votes.end(), 0.0) / votes.size();
      return std::clamp(2.0 * auc - 1.0, 0.0, 1.0);
    };
    // The stored views keep no VFH copy (the index holds it, see Add):
    // the sampled ones get theirs back once, for both passes below.
    std::unordered_map<int64_t, ViewDescriptor> sampled;
    sampled.reserve(ids.size());
    for (int64_t id : ids) {
      ViewDescriptor d = views.at(id).descriptor;
      auto vfh = index.Descriptor(id);
      if (vfh.ok()) d.vfh = std::move(vfh).value();
      sampled.emplace(id, std::move(d));
    }
    // The sampled views are independent: chunks of them run on both cores
    // (internal::ParallelChunks; the index and the colour table are
    // read-only here), and their figures are concatenated in sample order,
    // so the scales are those of one thread.
    struct ScaleFigures {
      std::vector<double> dv, dg, dc, geo_votes, col_votes;
    };
    std::vector<ScaleFigures> scale_parts(
        internal::ChunkCount(ids.size(), kCalibrationChunk));
    // The threshold pass below classifies every sampled view (Score) from
    // a kNN of its shortlist plus the view itself; this pass's kNN is made
    // at least that long and kept, so each sampled view is searched once
    // for both (a third of a 100k-view calibration's searches).
    const std::size_t first_k =
        std::max<std::size_t>(32, ShortlistSize(opt) + 1);
    // Empty where the search failed (a search that ran holds the view
    // itself at least): Score then searches again.
    std::vector<std::vector<Neighbor>> knn(ids.size());
    internal::ParallelChunks(
        ids.size(), kCalibrationChunk,
        [&](std::size_t chunk, std::size_t begin, std::size_t end) {
          ScaleFigures& acc = scale_parts[chunk];
          for (std::size_t si = begin; si < end; ++si) {
            const int64_t id = ids[si];
            const View& v = views.at(id);
            const ViewDescriptor& vd = sampled.at(id);
            const auto& same = by_object.at(v.object);
            const View* best = nullptr;
            float best_d = std::numeric_limits<float>::infinity();
            const View* rival = nullptr;
            float rival_d = std::numeric_limits<float>::infinity();
            // Both the VFH-nearest same-object view and the VFH-nearest view of
            // another object come from the index's kNN when it holds them (the
            // filtered searches below otherwise): scanning every view for each
            // sampled view made the first
            // Classify O(1000 N) (75 s at 100k views). Below exact_search_max
            // the kNN is exact with ties by ascending id, i.e. the same views
            // the scans below pick (by_object lists are ascending).
            const bool want_same = same.size() >= 2;
            const bool want_rival = by_object.size() >= 2;
            // One kNN (of first_k, at least 32); what it misses comes from
            // the filtered searches below (growing k instead re-ranked up to
            // 4 x 2048 rows exactly per sampled view, ~40 s at 100k views
            // under load).
            const VfhIndex::Filter visible = visible_for(id);
            auto nn = index.Search(vd.vfh, std::min(first_k, views.size()),
                                   opt.metric);
            if (nn.ok()) {
              for (const Neighbor& n : *nn) {
                if (!visible(n.id)) continue;
                const View& o = views.at(n.id);
                if (o.object == v.object) {
                  if (!best) {
                    best = &o;
                    best_d = n.distance;
                  }
                } else if (!rival) {
                  rival = &o;
                  rival_d = n.distance;
                }
                if ((best || !want_same) && (rival || !want_rival)) break;
              }
              knn[si] = std::move(nn).value();
            }
            // Only when the kNN missed: a search restricted to the wanted views
            // (exact below exact_search_max, i.e. the original scans'
            // definition with ties by ascending id; the clustered path probes
            // further until it holds such views instead of scanning all N: with
            // many views per object the rival lay beyond the 64 re-ranked
            // candidates for most sampled views, and the O(N) scan made the
            // first Classify 70 s).
            auto nearest_where = [&](const VfhIndex::Filter& accept,
                                     float* dist) -> const View* {
              auto nn = index.Search(vd.vfh, 1, opt.metric, accept);
              if (!nn.ok() || nn->empty()) return nullptr;
              *dist = nn->front().distance;
              return &views.at(nn->front().id);
            };
            const int32_t own = object_of(id);
            if (!best && want_same) {
              best = nearest_where(
                  [&](int64_t other) {
                    return object_of(other) == own && visible(other);
                  },
                  &best_d);
            }
            if (!best) continue;
            if (std::isfinite(best_d)) acc.dv.push_back(best_d);
            Candidate c;
            FillGeometry(vd, *best, spreads, &c);
            acc.dg.push_back(c.geometry_distance);
            // Object-level colour distance, as Score uses it.
            auto object_color = [&](const std::string& object) {
              return ObjectColor(vd, object, &visible, &colors);
            };
            const auto cd = object_color(v.object);
            if (cd) acc.dc.push_back(*cd);
            // The VFH-nearest view of another object: the confuser the later
            // stages must beat.
            if (!rival && want_rival) {
              rival = nearest_where(
                  [&](int64_t other) { return object_of(other) != own; },
                  &rival_d);
            }
            if (!rival) continue;
            Candidate cr;
            FillGeometry(vd, *rival, spreads, &cr);
            acc.geo_votes.push_back(
                Vote(c.geometry_distance, cr.geometry_distance));
            if (cd) {
              if (auto cdr = object_color(rival->object)) {
                acc.col_votes.push_back(Vote(*cd, *cdr));
              }
            }
          }
        });
    for (const ScaleFigures& part : scale_parts) {
      dv.insert(dv.end(), part.dv.begin(), part.dv.end());
      dg.insert(dg.end(), part.dg.begin(), part.dg.end());
      dc.insert(dc.end(), part.dc.begin(), part.dc.end());
      geo_votes.insert(geo_votes.end(), part.geo_votes.begin(),
                       part.geo_votes.end());
      col_votes.insert(col_votes.end(), part.col_votes.begin(),
                       part.col_votes.end());
    }
    cal.w_geo = Weight(geo_votes);
    cal.w_col = Weight(col_votes);
    if (dv.empty()) {
      // No object has two views: fall back to the nearest view of any object.
      for (int64_t id : ids) {
        auto nn = index.Search(sampled.at(id).vfh, 2, opt.metric);
        if (!nn.ok()) continue;
        for (const Neighbor& n : *nn) {
          if (n.id != id && std::isfinite(n.distance)) {
            d_any.push_back(n.distance);
            break;
          }
        }
      }
      dv = d_any;
    }
    if (!dv.empty()) cal.s_vfh = std::max(kMinVfhScale, Median(dv));
    cal.s_geo = dg.empty() ? kMinGeometryScale
                           : std::max(kMinGeometryScale, Median(dg));
    cal.s_col = dc.empty() ? 1.0 : std::max(kMinColorScale, Median(dc));

    // Thresholds: classify every (sampled) view against all the others.
    if (views.size() < 2) return cal;  // nothing to compare with: no rejection
    std::vector<double> lv, lg, lc, ls;
    struct ThresholdFigures {
      std::vector<double> lv, lg, lc, ls;
    };
    std::vector<ThresholdFigures> threshold_parts(
        internal::ChunkCount(ids.size(), kCalibrationChunk));
    internal::ParallelChunks(
        ids.size(), kCalibrationChunk,
        [&](std::size_t chunk, std::size_t begin, std::size_t end) {
          ThresholdFigures& acc = threshold_parts[chunk];
          for (std::size_t si = begin; si < end; ++si) {
            const int64_t id = ids[si];
            const ViewDescriptor& vd = sampled.at(id);
            const VfhIndex::Filter visible = visible_for(id);
            auto cands = Score(vd, opt, cal, &visible, &spreads, &colors,
                               knn[si].empty() ? nullptr : &knn[si]);
            if (!cands.ok() || cands->empty()) continue;
            float min_vfh = std::numeric_limits<float>::infinity();
            for (const Candidate& c : *cands) {
              min_vfh = std::min(min_vfh, c.vfh_distance);
            }
            const Candidate& best = cands->front();
            if (std::isfinite(min_vfh)) acc.lv.push_back(min_vfh);
            // A view the robust spread calls an outlier of its object (a
            // cluster of something else, a merged or cut one) is many sigma
            // from every other view by design; letting the few such views
            // set the geometry and score thresholds would accept queries
            // just as far off. Their VFH and colour still count.
            const bool outlier = UsesGeometry(opt.stages) &&
                                 IsGeometryOutlier(views.at(id), spreads);
            if (UsesGeometry(opt.stages) && !outlier)
              acc.lg.push_back(best.geometry_distance);
            if (UsesColor(opt.stages) &&
                ColorDistance(vd, views.at(best.view_id).descriptor)) {
              acc.lc.push_back(best.color_distance);
            }
            if (std::isfinite(best.score) && !outlier) {
              acc.ls.push_back(best.score);
            }
          }
        });
    for (const ThresholdFigures& part : threshold_parts) {
      lv.insert(lv.end(), part.lv.begin(), part.lv.end());
      lg.insert(lg.end(), part.lg.begin(), part.lg.end());
      lc.insert(lc.end(), part.lc.begin(), part.lc.end());
      ls.insert(ls.end(), part.ls.begin(), part.ls.end());
    }
    auto threshold = [](const std::vector<double>& v, double floor) {
      if (v.empty()) return std::numeric_limits<double>::infinity();
      return std::max(floor, kThresholdMargin * Quantile(v, kThresholdQuantile));
    };
    cal.t_vfh = threshold(lv, kMinVfhScale);
    cal.t_geo = threshold(lg, kMinGeometryThreshold);
    cal.t_col = threshold(lc, kMinColorScale);
    cal.t_score = threshold(ls, 0.0);
    return cal;
  }

  Calibration GetCalibration(const ClassifyOptions& opt) const {
    std::lock_guard lock(cache_mu);
    const auto key = std::make_tuple(static_cast<int>(opt.metric),
                                     static_cast<int>(opt.stages), opt.k);
    auto it = cache.find(key);
    if (it != cache.end() && it->second.generation == generation) {
      return it->second;
    }
    // Computed under cache_mu: concurrent classifiers wait for one
    // calibration instead of each running the O(N^2) pass.
    Calibration cal = Calibrate(opt);
    cache[key] = cal;
    return cal;
  }

  void Changed() {
    ++generation;
    std::lock_guard lock(cache_mu);
    cache.clear();
    color_table.Reset();
    spread_table.Reset();
    fold_table.Reset();
  }
};

ModelSet::ModelSet() : impl_(std::make_unique<Impl>()) {}
ModelSet::~ModelSet() = default;

Status ModelSet::Add(View view) {
  if (view.object.empty()) return InvalidArgumentError("empty object name");
  if (view.object == kUnknownLabel) {
    return InvalidArgumentError("\"unknown\" is reserved and cannot name an object");
  }
  MUGSHOT_RETURN_IF_ERROR(ValidateDescriptor(view.descriptor, "view"));
  std::unique_lock gate(impl_->turnstile);
  std::unique_lock lock(impl_->mu);
  gate.unlock();
  Impl& im = *impl_;
  if (im.views.count(view.id) != 0) {
    return AlreadyExistsError("view " + std::to_string(view.id) +
                              " already exists");
  }
  MUGSHOT_RETURN_IF_ERROR(im.index.Add(view.id, view.descriptor.vfh));
  const std::string object = view.object;
  const int64_t id = view.id;
  // The index keeps the VFH (1.2 KB per view); a second copy here was a
  // quarter of the server's memory per view.
  std::vector<float>().swap(view.descriptor.vfh);
  im.views.emplace(id, std::move(view));
  auto& ids = im.by_object[object];
  // Ids usually arrive ascending (the database loads them in id order):
  // append instead of an O(n) insert.
  if (ids.empty() || ids.back() < id) {
    ids.push_back(id);
  } else {
    ids.insert(std::lower_bound(ids.begin(), ids.end(), id), id);
  }
  im.Changed();
  return OkStatus();
}

Status ModelSet::RemoveView(int64_t id) {
  std::unique_lock gate(impl_->turnstile);
  std::unique_lock lock(impl_->mu);
  gate.unlock();
  Impl& im = *impl_;
  auto it = im.views.find(id);
  if (it == im.views.end()) {
    return NotFoundError("view " + std::to_string(id) + " not found");
  }
  MUGSHOT_RETURN_IF_ERROR(im.index.Remove(id));
  const std::string object = it->second.object;
  im.views.erase(it);
  auto& ids = im.by_object[object];
  ids.erase(std::remove(ids.begin(), ids.end(), id), ids.end());
  if (ids.empty()) im.by_object.erase(object);
  im.Changed();
  return OkStatus();
}

std::size_t ModelSet::RemoveObject(const std::string& object) {
  std::unique_lock gate(impl_->turnstile);
  std::unique_lock lock(impl_->mu);
  gate.unlock();
  Impl& im = *impl_;
  auto it = im.by_object.find(object);
  if (it == im.by_object.end()) return 0;
  const std::vector<int64_t> ids = it->second;
  for (int64_t id : ids) {
    // Cannot fail: every id in by_object is in the index.
    (void)im.index.Remove(id);
    im.views.erase(id);
  }
  im.by_object.erase(object);
  im.Changed();
  return ids.size();
}

Status ModelSet::Prepare(const ClassifyOptions& options) const {
  if (options.k < 1) return InvalidArgumentError("k must be at least 1");
  { std::lock_guard gate(impl_->turnstile); }
  std::shared_lock lock(impl_->mu);
  if (impl_->views.empty()) return OkStatus();
  MUGSHOT_RETURN_IF_ERROR(impl_->index.Prepare());
  (void)impl_->GetCalibration(options);
  // Calibration builds it too, unless the calibration came from a snapshot
  // (LoadPrepared): then the first Classify would (~0.15 s at 100k views).
  if (UsesColor(options.stages)) (void)impl_->GetColorTable();
  if (UsesGeometry(options.stages)) (void)impl_->GetSpreadTable();
  return OkStatus();
}

void ModelSet::Reserve(std::size_t views) {
  std::unique_lock gate(impl_->turnstile);
  std::unique_lock lock(impl_->mu);
  gate.unlock();
  impl_->index.Reserve(views);
  impl_->views.reserve(views);
}

namespace {

// SavePrepared's layout, host byte order (the magic reads differently in
// the other one): magic, format, code hash (length + bytes), view count,
// has_lists; the lists (nlist, dim, nlist x dim centroid floats in the sqrt
// space, as many raw ones, nlist sizes, id count, ids); calibration count, each
// (metric, stages, k, the nine figures of Calibration).
constexpr uint32_t kPreparedMagic = 0x3150534du;  // "MSP1" little-endian
constexpr uint32_t kPreparedFormat = 1;
// A hash of the code whose results a snapshot holds (classifier.cc,
// index.cc and index_kernels.cc, from CMake), plus the kernel path this CPU
// takes (the AVX2 one rounds differently, so its lists differ): a snapshot
// of other code, or of the other path, is refused, never taken for current.
#ifndef MUGSHOT_PREPARED_CODE
#define MUGSHOT_PREPARED_CODE "unversioned"
#endif
std::string PreparedCode() {
  return std::string(MUGSHOT_PREPARED_CODE) +
         (internal::HasAvx2Fma() ? "+avx2" : "+portable");
}

class ByteWriter {
 public:
  template <typename T>
  void Put(const T& v) {
    const char* p = reinterpret_cast<const char*>(&v);
    out_.append(p, sizeof(T));
  }
  template <typename T>
  void PutArray(const std::vector<T>& v) {
    out_.append(reinterpret_cast<const char*>(v.data()), v.size() * sizeof(T));
  }
  std::string Take() { return std::move(out_); }

 private:
  std::string out_;
};

// Bounds-checked reads: every Get fails (and stays failed) past the end.
class ByteReader {
 public:
  explicit ByteReader(std::string_view in) : in_(in) {}
  template <typename T>
  bool Get(T* v) {
    if (!ok_ || in_.size() - pos_ < sizeof(T)) return ok_ = false;
    std::memcpy(v, in_.data() + pos_, sizeof(T));
    pos_ += sizeof(T);
    return true;
  }
  template <typename T>
  bool GetArray(std::size_t n, std::vector<T>* v) {
    if (!ok_ || n > (in_.size() - pos_) / sizeof(T)) return ok_ = false;
    v->resize(n);
    std::memcpy(v->data(), in_.data() + pos_, n * sizeof(T));
    pos_ += n * sizeof(T);
    return true;
  }
  bool ok() const { return ok_; }
  bool at_end() const { return pos_ == in_.size(); }

 private:
  std::string_view in_;
  std::size_t pos_ = 0;
  bool ok_ = true;
};

struct PreparedCalibration {
  int32_t metric = 0, stages = 0, k = 0;
  Calibration cal;
};

}  // namespace

bool ModelSet::IsPrepared(const ClassifyOptions& options) const {
  { std::lock_guard gate(impl_->turnstile); }
  std::shared_lock lock(impl_->mu);
  std::lock_guard cl(impl_->cache_mu);
  auto it = impl_->cache.find(std::make_tuple(static_cast<int>(options.metric),
                                              static_cast<int>(options.stages),
                                              options.k));
  return it != impl_->cache.end() &&
         it->second.generation == impl_->generation &&
         !impl_->index.NeedsLists();
}

std::string ModelSet::SavePrepared() const {
  { std::lock_guard gate(impl_->turnstile); }
  std::shared_lock lock(impl_->mu);
  const Impl& im = *impl_;
  ByteWriter w;
  w.Put(kPreparedMagic);
  w.Put(kPreparedFormat);
  const std::string code = PreparedCode();
  w.Put(static_cast<uint32_t>(code.size()));
  w.PutArray(std::vector<char>(code.begin(), code.end()));
  w.Put(static_cast<uint64_t>(im.views.size()));
  const std::optional<VfhIndex::Lists> lists = im.index.ExportLists();
  w.Put(static_cast<uint8_t>(lists.has_value()));
  if (lists) {
    w.Put(static_cast<uint32_t>(lists->sizes.size()));
    w.Put(static_cast<uint32_t>(im.index.dim()));
    w.PutArray(lists->centroids);
    w.PutArray(lists->raw_centroids);
    w.PutArray(lists->sizes);
    w.Put(static_cast<uint64_t>(lists->ids.size()));
    w.PutArray(lists->ids);
  }
  std::vector<PreparedCalibration> cals;
  {
    std::lock_guard cl(im.cache_mu);
    for (const auto& [key, cal] : im.cache) {
      if (cal.generation != im.generation) continue;
      cals.push_back(
          {std::get<0>(key), std::get<1>(key), std::get<2>(key), cal});
    }
  }
  w.Put(static_cast<uint32_t>(cals.size()));
  for (const PreparedCalibration& p : cals) {
    w.Put(p.metric);
    w.Put(p.stages);
    w.Put(p.k);
    for (double v :
         {p.cal.s_vfh, p.cal.s_geo, p.cal.s_col, p.cal.w_geo, p.cal.w_col,
          p.cal.t_vfh, p.cal.t_geo, p.cal.t_col, p.cal.t_score}) {
      w.Put(v);
    }
  }
  return w.Take();
}

Status ModelSet::LoadPrepared(std::string_view bytes) {
  ByteReader r(bytes);
  uint32_t magic = 0, format = 0, code_size = 0;
  if (!r.Get(&magic) || magic != kPreparedMagic) {
    return DataLossError("not a prepared-models snapshot (bad magic)");
  }
  if (!r.Get(&format) || format != kPreparedFormat) {
    return DataLossError("prepared-models snapshot format " +
                         std::to_string(format) + ", this build reads " +
                         std::to_string(kPreparedFormat));
  }
  std::vector<char> code;
  if (!r.Get(&code_size) || !r.GetArray(code_size, &code)) {
    return DataLossError("prepared-models snapshot truncated");
  }
  if (std::string(code.begin(), code.end()) != PreparedCode()) {
    return FailedPreconditionError(
        "prepared-models snapshot written by other classifier code (" +
        std::string(code.begin(), code.end()) + ", this build " +
        PreparedCode() + ")");
  }
  uint64_t views = 0;
  uint8_t has_lists = 0;
  r.Get(&views);
  r.Get(&has_lists);
  std::optional<VfhIndex::Lists> lists;
  if (has_lists) {
    lists.emplace();
    uint32_t nlist = 0, dim = 0;
    uint64_t nids = 0;
    r.Get(&nlist);
    r.Get(&dim);
    r.GetArray(std::size_t(nlist) * dim, &lists->centroids);
    r.GetArray(std::size_t(nlist) * dim, &lists->raw_centroids);
    r.GetArray(nlist, &lists->sizes);
    r.Get(&nids);
    r.GetArray(nids, &lists->ids);
    if (r.ok() && static_cast<int>(dim) != kVfhBins) {
      return InvalidArgumentError("prepared-models snapshot has " +
                                  std::to_string(dim) + "-bin lists, not " +
                                  std::to_string(kVfhBins));
    }
  }
  uint32_t ncal = 0;
  r.Get(&ncal);
  std::vector<PreparedCalibration> cals;
  for (uint32_t i = 0; i < ncal && r.ok(); ++i) {
    PreparedCalibration p;
    r.Get(&p.metric);
    r.Get(&p.stages);
    r.Get(&p.k);
    for (double* v :
         {&p.cal.s_vfh, &p.cal.s_geo, &p.cal.s_col, &p.cal.w_geo, &p.cal.w_col,
          &p.cal.t_vfh, &p.cal.t_geo, &p.cal.t_col, &p.cal.t_score}) {
      r.Get(v);
      if (std::isnan(*v)) {
        return DataLossError("prepared-models snapshot holds NaN");
      }
    }
    // What Calibrate can produce: finite positive scales, weights in [0, 1],
    // non-negative (possibly infinite) thresholds.
    const Calibration& c = p.cal;
    const bool scales = std::isfinite(c.s_vfh) && c.s_vfh > 0.0 &&
                        std::isfinite(c.s_geo) && c.s_geo > 0.0 &&
                        std::isfinite(c.s_col) && c.s_col > 0.0;
    const bool weights =
        c.w_geo >= 0.0 && c.w_geo <= 1.0 && c.w_col >= 0.0 && c.w_col <= 1.0;
    const bool thresholds =
        c.t_vfh >= 0.0 && c.t_geo >= 0.0 && c.t_col >= 0.0 && c.t_score >= 0.0;
    if (r.ok() && !(scales && weights && thresholds)) {
      return DataLossError(
          "prepared-models snapshot has a calibration out of range");
    }
    if (p.metric < 0 || p.metric >= static_cast<int>(kAllMetrics.size()) ||
        p.stages < 0 ||
        p.stages > static_cast<int>(Stages::kVfhGeometryColor) || p.k < 1) {
      return DataLossError(
          "prepared-models snapshot has a calibration for "
          "unknown options");
    }
    cals.push_back(p);
  }
  if (!r.ok()) return DataLossError("prepared-models snapshot truncated");
  if (!r.at_end()) {
    return DataLossError("prepared-models snapshot has trailing bytes");
  }

  std::unique_lock gate(impl_->turnstile);
  std::unique_lock lock(impl_->mu);
  gate.unlock();
  Impl& im = *impl_;
  if (views != im.views.size()) {
    return InvalidArgumentError("prepared-models snapshot of " +
                                std::to_string(views) + " views, not " +
                                std::to_string(im.views.size()));
  }
  // The lists last checked (ImportLists validates before it changes
  // anything), so a refused snapshot leaves the calibrations alone too.
  if (lists) MUGSHOT_RETURN_IF_ERROR(im.index.ImportLists(*lists));
  std::lock_guard cl(im.cache_mu);
  for (PreparedCalibration& p : cals) {
    p.cal.generation = im.generation;
    im.cache[std::make_tuple(p.metric, p.stages, p.k)] = p.cal;
  }
  return OkStatus();
}

std::size_t ModelSet::size() const {
  std::shared_lock lock(impl_->mu);
  return impl_->views.size();
}

std::vector<std::string> ModelSet::Objects() const {
  std::shared_lock lock(impl_->mu);
  std::vector<std::string> out;
  for (const auto& [name, ids] : impl_->by_object) out.push_back(name);
  return out;
}

namespace {

std::string Fmt(const char* fmt, double a, double b) {
  char buf[160];
  std::snprintf(buf, sizeof(buf), fmt, a, b);
  return buf;
}

}  // namespace

StatusOr<Recognition> ModelSet::Classify(const ViewDescriptor& query,
                                         const ClassifyOptions& options) const {
  if (options.k < 1) return InvalidArgumentError("k must be at least 1");
  if (!(options.min_confidence >= 0.0f && options.min_confidence <= 1.0f)) {
    return InvalidArgumentError("min_confidence must be in [0, 1]");
  }
  MUGSHOT_RETURN_IF_ERROR(ValidateDescriptor(query, "query"));
  { std::lock_guard gate(impl_->turnstile); }
  std::shared_lock lock(impl_->mu);
  const Impl& im = *impl_;
  if (im.views.empty()) {
    return FailedPreconditionError("the model set is empty");
  }
  const Calibration cal = im.GetCalibration(options);
  const std::shared_ptr<const ColorTable> colors =
      UsesColor(options.stages) ? im.GetColorTable() : nullptr;
  const std::shared_ptr<const SpreadTable> spreads =
      UsesGeometry(options.stages) ? im.GetSpreadTable() : nullptr;
  auto scored =
      im.Score(query, options, cal, nullptr, spreads.get(), colors.get());
  if (!scored.ok()) return scored.status();
  Recognition r;
  r.candidates = std::move(scored).value();
  if (r.candidates.empty()) return InternalError("VFH search found no views");
  const Candidate& best = r.candidates.front();
  r.best_label = best.label;
  r.label = best.label;

  // Confidence: softmax of -score over each object's best candidate. With a
  // single object among the candidates the worst candidate's score stands in
  // for the rest of the database (its views score at least that much).
  std::map<std::string, float> object_best;
  for (const Candidate& c : r.candidates) {
    auto it = object_best.find(c.label);
    if (it == object_best.end() || c.score < it->second) object_best[c.label] = c.score;
  }
  double z = 0.0;
  for (const auto& [name, s] : object_best) z += std::exp(-(s - best.score));
  if (object_best.size() == 1) {
    z += std::exp(-(r.candidates.back().score - best.score));
  }
  r.confidence = static_cast<float>(1.0 / z);

  if (!options.allow_unknown) return r;

  float min_vfh = std::numeric_limits<float>::infinity();
  for (const Candidate& c : r.candidates) min_vfh = std::min(min_vfh, c.vfh_distance);
  auto reject = [&](std::string reason, double value, double threshold) {
    r.label = kUnknownLabel;
    r.unknown_reason = std::move(reason);
    // How far beyond the threshold the evidence lies, in [0, 1).
    r.confidence = std::isfinite(value) && value > 0.0
                       ? static_cast<float>(1.0 - threshold / value)
                       : 1.0f;
    r.confidence = std::clamp(r.confidence, 0.0f, 1.0f);
  };
  if (!(min_vfh <= cal.t_vfh)) {
    reject(Fmt("vfh distance %.4g > threshold %.4g", min_vfh, cal.t_vfh),
           min_vfh, cal.t_vfh);
    return r;
  }
  if (UsesGeometry(options.stages) && best.geometry_distance > cal.t_geo) {
    // Is it the height that rules every candidate out?
    float min_dh = std::numeric_limits<float>::infinity();
    bool height_everywhere = true;
    for (const Candidate& c : r.candidates) {
      const float sigma =
          im.HeightSigmaMm(query, im.views.at(c.view_id), *spreads);
      min_dh = std::min(min_dh, std::fabs(c.height_diff_mm));
      if (std::fabs(c.height_diff_mm) <= kMinGeometryThreshold * sigma) {
        height_everywhere = false;
      }
    }
    if (height_everywhere) {
      reject(Fmt("height differs by %.1f mm from every candidate "
                 "(geometry distance %.3g sigma)",
                 min_dh, best.geometry_distance),
             best.geometry_distance, cal.t_geo);
    } else {
      reject(Fmt("geometry distance %.3g > threshold %.3g",
                 best.geometry_distance, cal.t_geo),
             best.geometry_distance, cal.t_geo);
    }
    return r;
  }
  if (UsesColor(options.stages) &&
      ColorDistance(query, im.views.at(best.view_id).descriptor) &&
      best.color_distance > cal.t_col) {
    reject(Fmt("color distance %.3g > threshold %.3g", best.color_distance,
               cal.t_col),
           best.color_distance, cal.t_col);
    return r;
  }
  if (best.score > cal.t_score) {
    reject(Fmt("score %.3g > threshold %.3g", best.score, cal.t_score),
           best.score, cal.t_score);
    return r;
  }
  if (r.confidence < options.min_confidence) {
    const float confidence = r.confidence;
    reject(Fmt("confidence %.3g < minimum %.3g", confidence,
               options.min_confidence),
           options.min_confidence, confidence);
  }
  return r;
}

}  // namespace mugshot
