// The colour stage's distances (see color_table.h): ColorDistance, and
// ObjectColor's bound-pruned search over a ColorTable.
#include "color_table.h"

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>

#include "mugshot/core/metrics.h"

namespace mugshot {
namespace internal {
namespace {

constexpr float kMaxColorDistance = 6.9f;  // -ln(1e-3)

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

}  // namespace

std::optional<float> ColorDistance(const ViewDescriptor& q,
                                   const ViewDescriptor& m) {
  if (q.color.empty() || m.color.empty() || q.color.size() != m.color.size()) {
    return std::nullopt;
  }
  const std::size_t bins = q.color.size() / 3;
  double sum = 0.0;
  for (int b = 0; b < 3; ++b) {
    float d =
        HistogramDistance(Metric::kBhattacharyya, q.color.data() + b * bins,
                          m.color.data() + b * bins, bins);
    if (!std::isfinite(d) || d > kMaxColorDistance) d = kMaxColorDistance;
    sum += std::max(0.0f, d);
  }
  return static_cast<float>(sum / 3.0);
}

ColorTable BuildColorTable(const ModelStore& store) {
  const auto& views = store.views;
  const auto& by_object = store.by_object;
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

// With a table: for views whose three block coefficients BC_b are all
// inside (2e-3, 0.9999), ColorDistance is -ln(BC_0 BC_1 BC_2) / 3 (no cap,
// no clamp), so among them the minimum is at the largest product; views
// near a cap or the clamp get the capped formula from the same float
// coefficients. Groups whose lower bound is not below the best distance
// found (minus kColorBoundSlack) are skipped (see ColorTable::Object). Only
// the winner goes through ColorDistance, so the result equals the plain
// loop's up to float rounding and the slack in near ties.
std::optional<float> ObjectColor(const ModelStore& store,
                                 const ViewDescriptor& q,
                                 const std::string& object,
                                 const VfhIndex::Filter* visible,
                                 const ColorTable* table) {
  std::optional<float> best;
  auto consider = [&](int64_t other) {
    auto d = ColorDistance(q, store.views.at(other).descriptor);
    if (d && (!best || *d < *best)) best = d;
  };
  const ColorTable::Object* o = nullptr;
  if (table && table->bins > 0 && q.color.size() == 3 * table->bins) {
    auto it = table->objects.find(object);
    if (it != table->objects.end()) o = &it->second;
  }
  if (!o) {
    for (int64_t other : store.by_object.at(object)) {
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
                     o->centres.data() + g * row + b * bins, Eigen::Index(bins))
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
        const float s = Eigen::Map<const Eigen::VectorXf>(x + b * bins, nb)
                            .dot(Eigen::Map<const Eigen::VectorXf>(
                                qs.data() + b * bins, nb));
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

}  // namespace internal
}  // namespace mugshot
