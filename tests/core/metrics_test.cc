#include "mugshot/core/metrics.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <vector>

namespace mugshot {
namespace {

float D(Metric m, const std::vector<float>& p, const std::vector<float>& q) {
  return HistogramDistance(m, p.data(), q.data(), p.size());
}

// p = (0.5, 0.5, 0), q = (0.25, 0.25, 0.5); p has a zero where q has mass.
const std::vector<float> kP = {0.5f, 0.5f, 0.0f};
const std::vector<float> kQ = {0.25f, 0.25f, 0.5f};

TEST(MetricsTest, L1) {
  // |0.5-0.25| + |0.5-0.25| + |0-0.5| = 0.25 + 0.25 + 0.5 = 1
  EXPECT_NEAR(D(Metric::kL1, kP, kQ), 1.0, 1e-7);
}

TEST(MetricsTest, L2) {
  // sqrt(0.0625 + 0.0625 + 0.25) = sqrt(0.375) = 0.6123724
  EXPECT_NEAR(D(Metric::kL2, kP, kQ), 0.6123724, 1e-6);
}

TEST(MetricsTest, Bhattacharyya) {
  // BC = sqrt(0.125) + sqrt(0.125) + 0 = 0.7071068; -ln(BC) = ln(2)/2
  EXPECT_NEAR(D(Metric::kBhattacharyya, kP, kQ), 0.3465736, 1e-6);
}

TEST(MetricsTest, KullbackLeibler) {
  // KL(p||q) = 0.5 ln(0.5/0.25) * 2 + 0 ln 0 = ln 2 (p's zero term is 0)
  EXPECT_NEAR(D(Metric::kKL, kP, kQ), 0.6931472, 1e-6);
  // KL(q||p): q3 = 0.5 meets p3 = 0 -> +inf
  EXPECT_EQ(D(Metric::kKL, kQ, kP), std::numeric_limits<float>::infinity());
}

TEST(MetricsTest, ChiSquared) {
  // (0.25^2 / 0.75) * 2 + 0.5^2 / 0.5 = 0.0833333 * 2 + 0.5 = 0.6666667
  EXPECT_NEAR(D(Metric::kChi2, kP, kQ), 0.6666667, 1e-6);
  // A bin empty in both contributes nothing (no 0/0):
  // p = (1, 0), q = (0.5, 0.5) plus a shared empty bin:
  // 0.25/1.5 + 0.25/0.5 = 0.1666667 + 0.5 = 0.6666667
  EXPECT_NEAR(D(Metric::kChi2, {1.0f, 0.0f, 0.0f}, {0.5f, 0.5f, 0.0f}),
              0.6666667, 1e-6);
}

TEST(MetricsTest, HistogramIntersection) {
  // 1 - (min(.5,.25) + min(.5,.25) + min(0,.5)) = 1 - 0.5 = 0.5
  EXPECT_NEAR(D(Metric::kHIK, kP, kQ), 0.5, 1e-7);
}

TEST(MetricsTest, DisjointHistograms) {
  const std::vector<float> a = {1.0f, 0.0f}, b = {0.0f, 1.0f};
  const float inf = std::numeric_limits<float>::infinity();
  EXPECT_NEAR(D(Metric::kL1, a, b), 2.0, 1e-7);                 // 1 + 1
  EXPECT_NEAR(D(Metric::kL2, a, b), std::sqrt(2.0), 1e-6);      // sqrt(1+1)
  EXPECT_EQ(D(Metric::kBhattacharyya, a, b), inf);              // -ln 0
  EXPECT_EQ(D(Metric::kKL, a, b), inf);                         // 1 ln(1/0)
  EXPECT_NEAR(D(Metric::kChi2, a, b), 2.0, 1e-7);               // 1/1 + 1/1
  EXPECT_NEAR(D(Metric::kHIK, a, b), 1.0, 1e-7);                // 1 - 0
}

TEST(MetricsTest, IdenticalHistogramsAreAtZero) {
  // Includes zero bins in both (0 ln 0, 0/0 must be skipped).
  std::vector<float> h = {0.1f, 0.0f, 0.2f, 0.3f, 0.0f, 0.4f};
  for (Metric m : kAllMetrics) {
    EXPECT_NEAR(D(m, h, h), 0.0, 1e-6) << MetricName(m);
    EXPECT_GE(D(m, h, h), 0.0f) << MetricName(m);
  }
}

TEST(MetricsTest, SymmetryWhereItHolds) {
  std::mt19937 rng(17);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  std::vector<float> p(308), q(308);
  float sp = 0, sq = 0;
  for (int i = 0; i < 308; ++i) {
    p[i] = u(rng);
    q[i] = u(rng);
    sp += p[i];
    sq += q[i];
  }
  for (int i = 0; i < 308; ++i) {
    p[i] /= sp;
    q[i] /= sq;
  }
  for (Metric m : kAllMetrics) {
    if (m == Metric::kKL) continue;  // KL is not symmetric
    EXPECT_NEAR(D(m, p, q), D(m, q, p), 1e-6) << MetricName(m);
    EXPECT_GT(D(m, p, q), 0.0f) << MetricName(m);
  }
  EXPECT_NE(D(Metric::kKL, p, q), D(Metric::kKL, q, p));
}

TEST(MetricsTest, DoubleAccumulation) {
  // 10^6 bins of 1e-6 vs 0: a float running sum gives 1.0090 (measured);
  // double accumulation gives 1 to float precision.
  std::vector<float> p(1000000, 1e-6f), q(1000000, 0.0f);
  EXPECT_NEAR(D(Metric::kL1, p, q), 1.0, 1e-5);
  EXPECT_NEAR(D(Metric::kHIK, p, p), 0.0, 1e-5);
}

TEST(MetricsTest, EmptyHistogramsReadNothing) {
  EXPECT_EQ(HistogramDistance(Metric::kL1, nullptr, nullptr, 0), 0.0f);
  EXPECT_EQ(HistogramDistance(Metric::kHIK, nullptr, nullptr, 0), 1.0f);
}

TEST(MetricsTest, NamesRoundTrip) {
  for (Metric m : kAllMetrics) {
    const auto parsed = ParseMetric(MetricName(m));
    ASSERT_TRUE(parsed.has_value()) << MetricName(m);
    EXPECT_EQ(*parsed, m);
  }
  EXPECT_EQ(MetricName(Metric::kBhattacharyya), "bhattacharyya");
  EXPECT_EQ(MetricName(Metric::kChi2), "chi2");
  EXPECT_EQ(ParseMetric("KL"), Metric::kKL);
  EXPECT_EQ(ParseMetric("Bhattacharyya"), Metric::kBhattacharyya);
  EXPECT_EQ(ParseMetric("chisquare"), Metric::kChi2);
  EXPECT_EQ(ParseMetric("Chi-Squared"), Metric::kChi2);
  EXPECT_EQ(ParseMetric("intersection"), Metric::kHIK);
  EXPECT_FALSE(ParseMetric("").has_value());
  EXPECT_FALSE(ParseMetric("l3").has_value());
  EXPECT_FALSE(ParseMetric("l1 ").has_value());
}

}  // namespace
}  // namespace mugshot
