// Histogram distances of the paper (Table 2). All take two histograms of equal
// length n; inputs are expected to be normalised (sum 1, entries >= 0) but the
// functions never read past n and never divide by zero:
//   L1            sum |p - q|
//   L2            sqrt(sum (p - q)^2)
//   Bhattacharyya -ln(sum sqrt(p q)); +inf when the histograms are disjoint
//   KL            sum p ln(p / q); terms with p = 0 are 0; +inf when some
//                 p > 0 meets q = 0 (p is the query, q the model)
//   Chi2          sum (p - q)^2 / (p + q); terms with p + q = 0 are 0
//   HIK           1 - sum min(p, q)   (histogram intersection as a distance)
// Thread-safe (pure functions).
#pragma once

#include <array>
#include <cstddef>
#include <optional>
#include <string_view>

namespace mugshot {

enum class Metric { kL1, kL2, kBhattacharyya, kKL, kChi2, kHIK };

inline constexpr std::array<Metric, 6> kAllMetrics = {
    Metric::kL1,  Metric::kL2,   Metric::kBhattacharyya,
    Metric::kKL,  Metric::kChi2, Metric::kHIK};

// "l1", "l2", "bhattacharyya", "kl", "chi2", "hik".
std::string_view MetricName(Metric m);
// Accepts the names above (case-insensitive); nullopt otherwise.
std::optional<Metric> ParseMetric(std::string_view name);

float HistogramDistance(Metric m, const float* p, const float* q,
                        std::size_t n);

}  // namespace mugshot
