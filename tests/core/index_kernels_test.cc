// Tests of the clustered index's float kernels (internal header
// core/src/index_kernels.h). Each kernel is checked against a double-precision
// reference on both paths (kBest is AVX2 + FMA where the CPU has them; on
// other CPUs both paths are the portable one and the tests still hold),
// including the shapes that exercise the kernels' tails: row counts that are
// not a multiple of the row group or block, centroid counts that leave a
// padded panel, dimensions below one vector.
#include "index_kernels.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <random>
#include <vector>

namespace mugshot::internal {
namespace {

struct Problem {
  int nlist, dim;
  std::size_t m;
  std::vector<float> centroids, half, rows;
};

// Histogram-like non-negative values, as the index's sqrt rows are.
Problem MakeProblem(int nlist, int dim, std::size_t m, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  Problem p{nlist, dim, m, {}, {}, {}};
  p.centroids.resize(static_cast<std::size_t>(nlist) * dim);
  for (float& v : p.centroids) v = u(rng);
  p.half.resize(nlist);
  for (int j = 0; j < nlist; ++j) {
    double s = 0.0;
    for (int d = 0; d < dim; ++d) {
      s += double(p.centroids[j * dim + d]) * p.centroids[j * dim + d];
    }
    p.half[j] = static_cast<float>(0.5 * s);
  }
  // Rows near random centroids, so the nearest one is well defined.
  std::uniform_int_distribution<int> pick(0, nlist - 1);
  std::normal_distribution<float> noise(0.0f, 0.05f);
  p.rows.resize(m * dim);
  for (std::size_t i = 0; i < m; ++i) {
    const int j = pick(rng);
    for (int d = 0; d < dim; ++d) {
      p.rows[i * dim + d] = p.centroids[j * dim + d] + noise(rng);
    }
  }
  return p;
}

double Distance2(const Problem& p, std::size_t i, int j) {
  double s = 0.0;
  for (int d = 0; d < p.dim; ++d) {
    const double e = double(p.rows[i * p.dim + d]) - p.centroids[j * p.dim + d];
    s += e * e;
  }
  return s;
}

void ExpectNearest(const Problem& p, KernelIsa isa) {
  const CentroidPanels panels(p.centroids.data(), p.half.data(), p.nlist,
                              p.dim);
  std::vector<int> out(p.m, -1);
  NearestCentroids(panels, p.rows.data(), p.m, out.data(), isa);
  for (std::size_t i = 0; i < p.m; ++i) {
    ASSERT_GE(out[i], 0) << "row " << i;
    ASSERT_LT(out[i], p.nlist) << "row " << i;
    double best = std::numeric_limits<double>::infinity();
    for (int j = 0; j < p.nlist; ++j) best = std::min(best, Distance2(p, i, j));
    // Float rounding of the dot products only: far below the gap between
    // centroids here.
    EXPECT_NEAR(Distance2(p, i, out[i]), best, 1e-3 * (1.0 + best))
        << "row " << i << " of " << p.m << ", nlist " << p.nlist << ", dim "
        << p.dim;
  }
}

TEST(IndexKernelsTest, NearestCentroidsMatchesTheReferenceOnEveryShape) {
  unsigned seed = 1;
  for (int nlist : {1, 15, 16, 17, 37, 316}) {
    for (int dim : {1, 5, 8, 13, 308}) {
      for (std::size_t m : {std::size_t{1}, std::size_t{3}, std::size_t{33},
                            std::size_t{130}}) {
        const Problem p = MakeProblem(nlist, dim, m, seed++);
        ExpectNearest(p, KernelIsa::kPortable);
        ExpectNearest(p, KernelIsa::kBest);
      }
    }
  }
}

TEST(IndexKernelsTest, BothPathsAgreeOnWellSeparatedRows) {
  const Problem p = MakeProblem(316, 308, 2000, 42);
  const CentroidPanels panels(p.centroids.data(), p.half.data(), p.nlist,
                              p.dim);
  std::vector<int> best(p.m), portable(p.m);
  NearestCentroids(panels, p.rows.data(), p.m, best.data(), KernelIsa::kBest);
  NearestCentroids(panels, p.rows.data(), p.m, portable.data(),
                   KernelIsa::kPortable);
  EXPECT_EQ(best, portable);
}

TEST(IndexKernelsTest, TiesGoToTheLowestCentroid) {
  // Centroids 3, 20 and 35 are the same vector (a padded panel holds 35):
  // every row nearest to it must get 3, on both paths.
  Problem p = MakeProblem(40, 24, 50, 7);
  for (int twin : {20, 35}) {
    for (int d = 0; d < p.dim; ++d) {
      p.centroids[twin * p.dim + d] = p.centroids[3 * p.dim + d];
    }
    p.half[twin] = p.half[3];
  }
  for (std::size_t i = 0; i < p.m; ++i) {
    for (int d = 0; d < p.dim; ++d) {
      p.rows[i * p.dim + d] = p.centroids[3 * p.dim + d];
    }
  }
  const CentroidPanels panels(p.centroids.data(), p.half.data(), p.nlist,
                              p.dim);
  for (KernelIsa isa : {KernelIsa::kBest, KernelIsa::kPortable}) {
    std::vector<int> out(p.m, -1);
    NearestCentroids(panels, p.rows.data(), p.m, out.data(), isa);
    for (std::size_t i = 0; i < p.m; ++i) EXPECT_EQ(out[i], 3) << "row " << i;
  }
}

TEST(IndexKernelsTest, DotAndSquaredDistanceMatchDoubleSums) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  for (int n : {0, 1, 7, 8, 9, 15, 16, 17, 31, 32, 33, 308}) {
    std::vector<float> a(n), b(n);
    for (float& v : a) v = u(rng);
    for (float& v : b) v = u(rng);
    double dot = 0.0, d2 = 0.0;
    for (int i = 0; i < n; ++i) {
      dot += double(a[i]) * b[i];
      d2 += (double(a[i]) - b[i]) * (double(a[i]) - b[i]);
    }
    for (KernelIsa isa : {KernelIsa::kBest, KernelIsa::kPortable}) {
      EXPECT_NEAR(Dot(a.data(), b.data(), n, isa), dot, 1e-5 * (1 + n))
          << "n " << n;
      EXPECT_NEAR(SquaredDistance(a.data(), b.data(), n, isa), d2,
                  1e-5 * (1 + n))
          << "n " << n;
    }
  }
}

TEST(IndexKernelsTest, HistogramSumsMatchDoubleSumsOnBothPaths) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> u(0.0f, 0.01f);
  std::bernoulli_distribution empty(0.3);
  for (int n : {0, 1, 3, 4, 5, 7, 8, 9, 12, 17, 308}) {
    std::vector<float> q(n), p(n);
    // Bins empty in one histogram or both (chi2 skips q + p == 0).
    for (int i = 0; i < n; ++i) {
      q[i] = empty(rng) ? 0.0f : u(rng);
      p[i] = empty(rng) ? 0.0f : u(rng);
    }
    if (n > 2) q[2] = p[2] = 0.0f;
    double chi2 = 0.0, l1 = 0.0, l2 = 0.0, hik = 0.0;
    for (int i = 0; i < n; ++i) {
      const double a = q[i], b = p[i];
      if (a + b > 0.0) chi2 += (a - b) * (a - b) / (a + b);
      l1 += std::fabs(a - b);
      l2 += (a - b) * (a - b);
      hik += std::min(a, b);
    }
    for (KernelIsa isa : {KernelIsa::kBest, KernelIsa::kPortable}) {
      SCOPED_TRACE(::testing::Message() << "n " << n << " portable "
                                        << (isa == KernelIsa::kPortable));
      // Double sums in another order: equal to the last few bits.
      const double tol = 1e-14;
      const double c = Chi2Sum(q.data(), p.data(), n, isa);
      EXPECT_TRUE(std::isfinite(c));
      EXPECT_NEAR(c, chi2, tol);
      EXPECT_NEAR(L1Sum(q.data(), p.data(), n, isa), l1, tol);
      EXPECT_NEAR(L2SquaredSum(q.data(), p.data(), n, isa), l2, tol);
      EXPECT_NEAR(MinSum(q.data(), p.data(), n, isa), hik, tol);
      // As floats (what the index returns) they agree exactly here.
      EXPECT_EQ(static_cast<float>(c), static_cast<float>(chi2));
    }
  }
  // Every bin empty in both: 0, not NaN.
  const std::vector<float> none(308, 0.0f);
  EXPECT_EQ(Chi2Sum(none.data(), none.data(), 308), 0.0);
}

TEST(IndexKernelsTest, KlAndBhattacharyyaSumsMatchTheSparseLoops) {
  std::mt19937 rng(13);
  std::uniform_real_distribution<float> u(0.001f, 0.01f);
  std::bernoulli_distribution empty(0.3);
  for (int n : {1, 3, 4, 5, 8, 9, 17, 308}) {
    std::vector<float> q(n), p(n), lp(n), sp(n);
    std::vector<double> q_log(n, 0.0), q_sqrt(n, 0.0);
    for (int i = 0; i < n; ++i) {
      q[i] = empty(rng) ? 0.0f : u(rng);
      // p may be empty only where q is (else KL is infinite: below).
      p[i] = q[i] == 0.0f && empty(rng) ? 0.0f : u(rng);
      lp[i] = std::log(p[i]);  // -inf where p is 0
      sp[i] = std::sqrt(p[i]);
      if (q[i] > 0.0f) {
        q_log[i] = std::log(double(q[i]));
        q_sqrt[i] = std::sqrt(double(q[i]));
      }
    }
    double kl = 0.0, bc = 0.0;
    for (int i = 0; i < n; ++i) {
      if (q[i] <= 0.0f) continue;
      kl += double(q[i]) * (q_log[i] - lp[i]);
      bc += q_sqrt[i] * sp[i];
    }
    for (KernelIsa isa : {KernelIsa::kBest, KernelIsa::kPortable}) {
      SCOPED_TRACE(::testing::Message() << "n " << n << " portable "
                                        << (isa == KernelIsa::kPortable));
      EXPECT_NEAR(KlSum(q.data(), p.data(), q_log.data(), lp.data(), n, isa),
                  kl, 1e-14);
      EXPECT_NEAR(BhattacharyyaSum(q_sqrt.data(), sp.data(), n, isa), bc,
                  1e-14);
      // A used bin (q > 0) with p = 0, at every position: infinite.
      for (int at = 0; at < n; ++at) {
        if (q[at] <= 0.0f) continue;
        std::vector<float> p0 = p, lp0 = lp;
        p0[at] = 0.0f;
        lp0[at] = -std::numeric_limits<float>::infinity();
        EXPECT_EQ(KlSum(q.data(), p0.data(), q_log.data(), lp0.data(), n, isa),
                  std::numeric_limits<double>::infinity())
            << "p = 0 at " << at;
      }
    }
  }
}

}  // namespace
}  // namespace mugshot::internal
