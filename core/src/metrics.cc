#include "mugshot/core/metrics.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <limits>
#include <string>

namespace mugshot {
namespace {

// Every sum is accumulated in double: a 308-bin histogram of ~1e-3 entries
// loses several digits in float, which reorders near-tied kNN candidates.
constexpr double kInf = std::numeric_limits<double>::infinity();

double L1(const float* p, const float* q, std::size_t n) {
  double s = 0.0;
  for (std::size_t i = 0; i < n; ++i) s += std::abs(double{p[i]} - q[i]);
  return s;
}

double L2(const float* p, const float* q, std::size_t n) {
  double s = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    const double d = double{p[i]} - q[i];
    s += d * d;
  }
  return std::sqrt(s);
}

double Bhattacharyya(const float* p, const float* q, std::size_t n) {
  double bc = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    const double pq = double{p[i]} * q[i];
    // A negative product can only come from malformed input; treat it as no
    // overlap rather than producing NaN.
    if (pq > 0.0) bc += std::sqrt(pq);
  }
  if (bc <= 0.0) return kInf;
  // Rounding can push the coefficient of identical histograms just above 1;
  // the distance is non-negative by definition.
  return std::max(0.0, -std::log(bc));
}

double Kl(const float* p, const float* q, std::size_t n) {
  double s = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    const double pi = p[i];
    if (pi <= 0.0) continue;  // 0 ln 0 = 0
    const double qi = q[i];
    if (qi <= 0.0) return kInf;
    s += pi * std::log(pi / qi);
  }
  return s;
}

double Chi2(const float* p, const float* q, std::size_t n) {
  double s = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    const double sum = double{p[i]} + q[i];
    if (sum == 0.0) continue;
    const double d = double{p[i]} - q[i];
    s += d * d / sum;
  }
  return s;
}

double Hik(const float* p, const float* q, std::size_t n) {
  double s = 0.0;
  for (std::size_t i = 0; i < n; ++i) s += std::min(p[i], q[i]);
  // Float histograms "summing to 1" may sum to 1 + 1e-7; a distance must not
  // go negative, or identical views would rank below each other's copies.
  return std::max(0.0, 1.0 - s);
}

}  // namespace

std::string_view MetricName(Metric m) {
  switch (m) {
    case Metric::kL1: return "l1";
    case Metric::kL2: return "l2";
    case Metric::kBhattacharyya: return "bhattacharyya";
    case Metric::kKL: return "kl";
    case Metric::kChi2: return "chi2";
    case Metric::kHIK: return "hik";
  }
  return "unknown";
}

std::optional<Metric> ParseMetric(std::string_view name) {
  std::string lower(name);
  std::transform(lower.begin(), lower.end(), lower.begin(),
                 [](unsigned char c) { return std::tolower(c); });
  for (Metric m : kAllMetrics) {
    if (lower == MetricName(m)) return m;
  }
  // Spellings used in the literature and in other tools' flags.
  if (lower == "chisquare" || lower == "chi-square" || lower == "chi-squared")
    return Metric::kChi2;
  if (lower == "intersection") return Metric::kHIK;
  return std::nullopt;
}

float HistogramDistance(Metric m, const float* p, const float* q,
                        std::size_t n) {
  // n = 0 needs no special case: the loops read nothing and the formulas
  // give L1 = L2 = KL = Chi2 = 0, HIK = 1, Bhattacharyya = +inf.
  double d = 0.0;
  switch (m) {
    case Metric::kL1: d = L1(p, q, n); break;
    case Metric::kL2: d = L2(p, q, n); break;
    case Metric::kBhattacharyya: d = Bhattacharyya(p, q, n); break;
    case Metric::kKL: d = Kl(p, q, n); break;
    case Metric::kChi2: d = Chi2(p, q, n); break;
    case Metric::kHIK: d = Hik(p, q, n); break;
  }
  return static_cast<float>(d);
}

}  // namespace mugshot
