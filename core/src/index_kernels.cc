#include "index_kernels.h"

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#define MUGSHOT_KERNELS_X86 1
#include <immintrin.h>
#endif

namespace mugshot {
namespace internal {
namespace {

using RowMatrixXf =
    Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// The Eigen path the index used before these kernels: blocks of rows
// through one matrix product each (the whole m x nlist product at once
// would be 126 MB at 100k rows).
void NearestCentroidsPortable(const CentroidPanels& c, const float* rows,
                              std::size_t m, int* out) {
  constexpr std::size_t kBlock = 4096;
  const Eigen::Map<const RowMatrixXf> centroids(c.centroid(0), c.nlist(),
                                                c.dim());
  Eigen::VectorXf half(c.nlist());
  for (int j = 0; j < c.nlist(); ++j) half[j] = c.centroid_half_norm2(j);
  for (std::size_t b = 0; b < m; b += kBlock) {
    const std::size_t len = std::min(kBlock, m - b);
    const Eigen::Map<const RowMatrixXf> x(
        rows + b * c.dim(), static_cast<Eigen::Index>(len), c.dim());
    const Eigen::MatrixXf dots = x * centroids.transpose();  // len x nlist
    for (std::size_t i = 0; i < len; ++i) {
      Eigen::Index best = 0;
      (half.transpose() - dots.row(static_cast<Eigen::Index>(i)))
          .minCoeff(&best);
      out[b + i] = static_cast<int>(best);
    }
  }
}

enum class SumKind { kChi2, kL1, kL2Squared, kMin };

// One bin's double term of each sum (the AVX2 Term's scalar twin).
template <SumKind K>
inline double ScalarTerm(double a, double b) {
  if constexpr (K == SumKind::kChi2) {
    const double sum = a + b;
    return sum > 0.0 ? (a - b) * (a - b) / sum : 0.0;
  } else if constexpr (K == SumKind::kL1) {
    return std::fabs(a - b);
  } else if constexpr (K == SumKind::kL2Squared) {
    return (a - b) * (a - b);
  } else {
    return std::min(a, b);
  }
}

// The portable sums, bin by bin in double (chi2 adds 0.0 for an empty bin,
// which leaves the sum as skipping it did).
template <SumKind K>
double SumPortable(const float* q, const float* p, int n) {
  double s = 0.0;
  for (int i = 0; i < n; ++i) s += ScalarTerm<K>(q[i], p[i]);
  return s;
}

double KlSumPortable(const float* q, const float* p, const double* q_log,
                     const float* lp, int n) {
  double s = 0.0;
  for (int i = 0; i < n; ++i) {
    if (!(q[i] > 0.0f)) continue;
    if (p[i] <= 0.0f) return std::numeric_limits<double>::infinity();
    s += double(q[i]) * (q_log[i] - lp[i]);
  }
  return s;
}

// Zero bins add +0.0, which leaves the sum as the sparse loop over q > 0
// bins had it.
double BhattacharyyaSumPortable(const double* q_sqrt, const float* sp, int n) {
  double s = 0.0;
  for (int i = 0; i < n; ++i) s += q_sqrt[i] * sp[i];
  return s;
}

#ifdef MUGSHOT_KERNELS_X86
// Four rows against one 16-centroid panel: eight 8-lane accumulators, two
// panel loads and four broadcasts per dimension (fused multiply-adds are the
// bound: 64 per 4 cycles at two per cycle). A block of rows visits every
// panel while the panel is in L1.
__attribute__((target("avx2,fma"))) void NearestCentroidsAvx2(
    const CentroidPanels& c, const float* rows, std::size_t m, int* out) {
  constexpr std::size_t kBlock = 32;
  constexpr int kW = CentroidPanels::kWidth;
  const int dim = c.dim();
  alignas(32) float dots[4][kW];
  float best[kBlock];
  for (std::size_t b = 0; b < m; b += kBlock) {
    const std::size_t len = std::min(kBlock, m - b);
    std::fill(best, best + len, std::numeric_limits<float>::infinity());
    std::fill(out + b, out + b + len, 0);
    for (int p = 0; p < c.panels(); ++p) {
      const float* panel = c.panel(p);
      const float* half = c.half_norm2(p);
      for (std::size_t i = 0; i < len; i += 4) {
        const std::size_t here = std::min<std::size_t>(4, len - i);
        // A short last group repeats its last row (its result is unused).
        const float* x[4];
        for (std::size_t k = 0; k < 4; ++k) {
          x[k] = rows + (b + i + std::min(k, here - 1)) * dim;
        }
        __m256 a00 = _mm256_setzero_ps(), a01 = _mm256_setzero_ps();
        __m256 a10 = _mm256_setzero_ps(), a11 = _mm256_setzero_ps();
        __m256 a20 = _mm256_setzero_ps(), a21 = _mm256_setzero_ps();
        __m256 a30 = _mm256_setzero_ps(), a31 = _mm256_setzero_ps();
        const float* col = panel;
        for (int d = 0; d < dim; ++d, col += kW) {
          const __m256 c0 = _mm256_loadu_ps(col);
          const __m256 c1 = _mm256_loadu_ps(col + 8);
          __m256 v = _mm256_broadcast_ss(x[0] + d);
          a00 = _mm256_fmadd_ps(v, c0, a00);
          a01 = _mm256_fmadd_ps(v, c1, a01);
          v = _mm256_broadcast_ss(x[1] + d);
          a10 = _mm256_fmadd_ps(v, c0, a10);
          a11 = _mm256_fmadd_ps(v, c1, a11);
          v = _mm256_broadcast_ss(x[2] + d);
          a20 = _mm256_fmadd_ps(v, c0, a20);
          a21 = _mm256_fmadd_ps(v, c1, a21);
          v = _mm256_broadcast_ss(x[3] + d);
          a30 = _mm256_fmadd_ps(v, c0, a30);
          a31 = _mm256_fmadd_ps(v, c1, a31);
        }
        _mm256_store_ps(dots[0], a00);
        _mm256_store_ps(dots[0] + 8, a01);
        _mm256_store_ps(dots[1], a10);
        _mm256_store_ps(dots[1] + 8, a11);
        _mm256_store_ps(dots[2], a20);
        _mm256_store_ps(dots[2] + 8, a21);
        _mm256_store_ps(dots[3], a30);
        _mm256_store_ps(dots[3] + 8, a31);
        for (std::size_t k = 0; k < here; ++k) {
          // Strictly smaller, in ascending centroid order: ties keep the
          // lowest index, as Eigen's minCoeff does.
          for (int l = 0; l < kW; ++l) {
            const float v = half[l] - dots[k][l];
            if (v < best[i + k]) {
              best[i + k] = v;
              out[b + i + k] = p * kW + l;
            }
          }
        }
      }
    }
  }
}

__attribute__((target("avx2,fma"))) float HorizontalSum(__m256 v) {
  const __m128 s =
      _mm_add_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps(v, 1));
  const __m128 t = _mm_add_ps(s, _mm_movehl_ps(s, s));
  return _mm_cvtss_f32(_mm_add_ss(t, _mm_movehdup_ps(t)));
}

__attribute__((target("avx2,fma"))) float DotAvx2(const float* a,
                                                  const float* b, int n) {
  __m256 s0 = _mm256_setzero_ps(), s1 = _mm256_setzero_ps();
  __m256 s2 = _mm256_setzero_ps(), s3 = _mm256_setzero_ps();
  int i = 0;
  for (; i + 32 <= n; i += 32) {
    s0 = _mm256_fmadd_ps(_mm256_loadu_ps(a + i), _mm256_loadu_ps(b + i), s0);
    s1 = _mm256_fmadd_ps(_mm256_loadu_ps(a + i + 8), _mm256_loadu_ps(b + i + 8),
                         s1);
    s2 = _mm256_fmadd_ps(_mm256_loadu_ps(a + i + 16),
                         _mm256_loadu_ps(b + i + 16), s2);
    s3 = _mm256_fmadd_ps(_mm256_loadu_ps(a + i + 24),
                         _mm256_loadu_ps(b + i + 24), s3);
  }
  for (; i + 8 <= n; i += 8) {
    s0 = _mm256_fmadd_ps(_mm256_loadu_ps(a + i), _mm256_loadu_ps(b + i), s0);
  }
  float sum = HorizontalSum(
      _mm256_add_ps(_mm256_add_ps(s0, s1), _mm256_add_ps(s2, s3)));
  for (; i < n; ++i) sum += a[i] * b[i];
  return sum;
}

__attribute__((target("avx2,fma"))) float SquaredDistanceAvx2(const float* a,
                                                              const float* b,
                                                              int n) {
  __m256 s0 = _mm256_setzero_ps(), s1 = _mm256_setzero_ps();
  int i = 0;
  for (; i + 16 <= n; i += 16) {
    const __m256 d0 =
        _mm256_sub_ps(_mm256_loadu_ps(a + i), _mm256_loadu_ps(b + i));
    const __m256 d1 =
        _mm256_sub_ps(_mm256_loadu_ps(a + i + 8), _mm256_loadu_ps(b + i + 8));
    s0 = _mm256_fmadd_ps(d0, d0, s0);
    s1 = _mm256_fmadd_ps(d1, d1, s1);
  }
  for (; i + 8 <= n; i += 8) {
    const __m256 d0 =
        _mm256_sub_ps(_mm256_loadu_ps(a + i), _mm256_loadu_ps(b + i));
    s0 = _mm256_fmadd_ps(d0, d0, s0);
  }
  float sum = HorizontalSum(_mm256_add_ps(s0, s1));
  for (; i < n; ++i) sum += (a[i] - b[i]) * (a[i] - b[i]);
  return sum;
}

// One bin's double term of each sum, four bins at a time.
template <SumKind K>
__attribute__((target("avx2,fma"), always_inline)) inline __m256d Term(
    __m256d a, __m256d b) {
  if constexpr (K == SumKind::kChi2) {
    const __m256d sum = _mm256_add_pd(a, b);
    const __m256d d = _mm256_sub_pd(a, b);
    // Empty bins (sum 0) give 0 / 0 = NaN, masked to 0.
    const __m256d keep = _mm256_cmp_pd(sum, _mm256_setzero_pd(), _CMP_GT_OQ);
    return _mm256_and_pd(keep, _mm256_div_pd(_mm256_mul_pd(d, d), sum));
  } else if constexpr (K == SumKind::kL1) {
    return _mm256_andnot_pd(_mm256_set1_pd(-0.0), _mm256_sub_pd(a, b));
  } else if constexpr (K == SumKind::kL2Squared) {
    const __m256d d = _mm256_sub_pd(a, b);
    return _mm256_mul_pd(d, d);
  } else {
    // MINPD returns its second operand unless the first is smaller: (b, a)
    // is std::min(a, b), NaN and signed zeros included.
    return _mm256_min_pd(b, a);
  }
}

__attribute__((target("avx2,fma"))) double Reduce(__m256d a, __m256d b) {
  const __m256d t = _mm256_add_pd(a, b);
  const __m128d h =
      _mm_add_pd(_mm256_castpd256_pd128(t), _mm256_extractf128_pd(t, 1));
  return _mm_cvtsd_f64(_mm_add_sd(h, _mm_unpackhi_pd(h, h)));
}

// Four bins per step, widened to double; two accumulators hide the add
// latency.
template <SumKind K>
__attribute__((target("avx2,fma"))) double SumAvx2(const float* q,
                                                   const float* p, int n) {
  __m256d s0 = _mm256_setzero_pd(), s1 = _mm256_setzero_pd();
  int i = 0;
  for (; i + 8 <= n; i += 8) {
    s0 = _mm256_add_pd(s0, Term<K>(_mm256_cvtps_pd(_mm_loadu_ps(q + i)),
                                   _mm256_cvtps_pd(_mm_loadu_ps(p + i))));
    s1 = _mm256_add_pd(s1, Term<K>(_mm256_cvtps_pd(_mm_loadu_ps(q + i + 4)),
                                   _mm256_cvtps_pd(_mm_loadu_ps(p + i + 4))));
  }
  for (; i + 4 <= n; i += 4) {
    s0 = _mm256_add_pd(s0, Term<K>(_mm256_cvtps_pd(_mm_loadu_ps(q + i)),
                                   _mm256_cvtps_pd(_mm_loadu_ps(p + i))));
  }
  return Reduce(s0, s1) + SumPortable<K>(q + i, p + i, n - i);
}

// Four bins of KlSumAvx2: unused bins (q = 0) may hold ln p = -inf, so
// their terms are masked, not multiplied in.
__attribute__((target("avx2,fma"), always_inline)) inline void KlStep(
    const float* q, const float* p, const double* q_log, const float* lp,
    __m256d* bad, __m256d* acc) {
  const __m256d zero = _mm256_setzero_pd();
  const __m256d qd = _mm256_cvtps_pd(_mm_loadu_ps(q));
  const __m256d pd = _mm256_cvtps_pd(_mm_loadu_ps(p));
  const __m256d used = _mm256_cmp_pd(qd, zero, _CMP_GT_OQ);
  *bad = _mm256_or_pd(*bad,
                      _mm256_and_pd(used, _mm256_cmp_pd(pd, zero, _CMP_LE_OQ)));
  const __m256d diff =
      _mm256_sub_pd(_mm256_loadu_pd(q_log), _mm256_cvtps_pd(_mm_loadu_ps(lp)));
  *acc = _mm256_add_pd(*acc, _mm256_and_pd(used, _mm256_mul_pd(qd, diff)));
}

__attribute__((target("avx2,fma"))) double KlSumAvx2(const float* q,
                                                     const float* p,
                                                     const double* q_log,
                                                     const float* lp, int n) {
  __m256d s0 = _mm256_setzero_pd(), s1 = s0, bad = s0;
  int i = 0;
  for (; i + 8 <= n; i += 8) {
    KlStep(q + i, p + i, q_log + i, lp + i, &bad, &s0);
    KlStep(q + i + 4, p + i + 4, q_log + i + 4, lp + i + 4, &bad, &s1);
  }
  for (; i + 4 <= n; i += 4) KlStep(q + i, p + i, q_log + i, lp + i, &bad, &s0);
  if (_mm256_movemask_pd(bad) != 0) {
    return std::numeric_limits<double>::infinity();
  }
  return Reduce(s0, s1) + KlSumPortable(q + i, p + i, q_log + i, lp + i, n - i);
}

__attribute__((target("avx2,fma"))) double BhattacharyyaSumAvx2(
    const double* q_sqrt, const float* sp, int n) {
  __m256d s0 = _mm256_setzero_pd(), s1 = _mm256_setzero_pd();
  int i = 0;
  for (; i + 8 <= n; i += 8) {
    s0 = _mm256_fmadd_pd(_mm256_loadu_pd(q_sqrt + i),
                         _mm256_cvtps_pd(_mm_loadu_ps(sp + i)), s0);
    s1 = _mm256_fmadd_pd(_mm256_loadu_pd(q_sqrt + i + 4),
                         _mm256_cvtps_pd(_mm_loadu_ps(sp + i + 4)), s1);
  }
  for (; i + 4 <= n; i += 4) {
    s0 = _mm256_fmadd_pd(_mm256_loadu_pd(q_sqrt + i),
                         _mm256_cvtps_pd(_mm_loadu_ps(sp + i)), s0);
  }
  return Reduce(s0, s1) + BhattacharyyaSumPortable(q_sqrt + i, sp + i, n - i);
}
#endif

bool UseAvx2(KernelIsa isa) { return isa == KernelIsa::kBest && HasAvx2Fma(); }

template <SumKind K>
double Sum(const float* q, const float* p, int n, KernelIsa isa) {
#ifdef MUGSHOT_KERNELS_X86
  if (UseAvx2(isa)) return SumAvx2<K>(q, p, n);
#endif
  return SumPortable<K>(q, p, n);
}

}  // namespace

bool HasAvx2Fma() {
#ifdef MUGSHOT_KERNELS_X86
  static const bool has =
      __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
  return has;
#else
  return false;
#endif
}

CentroidPanels::CentroidPanels(const float* centroids, const float* half_norm2,
                               int nlist, int dim)
    : nlist_(nlist),
      dim_(dim),
      panels_((nlist + kWidth - 1) / kWidth),
      data_(static_cast<std::size_t>(panels_) * dim * kWidth, 0.0f),
      half_norm2_(static_cast<std::size_t>(panels_) * kWidth,
                  std::numeric_limits<float>::infinity()),
      rows_(centroids, centroids + static_cast<std::size_t>(nlist) * dim) {
  for (int j = 0; j < nlist; ++j) {
    const int p = j / kWidth, l = j % kWidth;
    float* panel = data_.data() + static_cast<std::size_t>(p) * dim * kWidth;
    const float* row = centroids + static_cast<std::size_t>(j) * dim;
    for (int d = 0; d < dim; ++d) panel[d * kWidth + l] = row[d];
    half_norm2_[j] = half_norm2[j];
  }
}

void NearestCentroids(const CentroidPanels& c, const float* rows, std::size_t m,
                      int* out, KernelIsa isa) {
#ifdef MUGSHOT_KERNELS_X86
  if (UseAvx2(isa)) {
    NearestCentroidsAvx2(c, rows, m, out);
    return;
  }
#endif
  NearestCentroidsPortable(c, rows, m, out);
}

double Chi2Sum(const float* q, const float* p, int n, KernelIsa isa) {
  return Sum<SumKind::kChi2>(q, p, n, isa);
}

double L1Sum(const float* q, const float* p, int n, KernelIsa isa) {
  return Sum<SumKind::kL1>(q, p, n, isa);
}

double L2SquaredSum(const float* q, const float* p, int n, KernelIsa isa) {
  return Sum<SumKind::kL2Squared>(q, p, n, isa);
}

double MinSum(const float* q, const float* p, int n, KernelIsa isa) {
  return Sum<SumKind::kMin>(q, p, n, isa);
}

double KlSum(const float* q, const float* p, const double* q_log,
             const float* lp, int n, KernelIsa isa) {
#ifdef MUGSHOT_KERNELS_X86
  if (UseAvx2(isa)) return KlSumAvx2(q, p, q_log, lp, n);
#endif
  return KlSumPortable(q, p, q_log, lp, n);
}

double BhattacharyyaSum(const double* q_sqrt, const float* sp, int n,
                        KernelIsa isa) {
#ifdef MUGSHOT_KERNELS_X86
  if (UseAvx2(isa)) return BhattacharyyaSumAvx2(q_sqrt, sp, n);
#endif
  return BhattacharyyaSumPortable(q_sqrt, sp, n);
}

float Dot(const float* a, const float* b, int n, KernelIsa isa) {
#ifdef MUGSHOT_KERNELS_X86
  if (UseAvx2(isa)) return DotAvx2(a, b, n);
#endif
  return Eigen::Map<const Eigen::VectorXf>(a, n).dot(
      Eigen::Map<const Eigen::VectorXf>(b, n));
}

float SquaredDistance(const float* a, const float* b, int n, KernelIsa isa) {
#ifdef MUGSHOT_KERNELS_X86
  if (UseAvx2(isa)) return SquaredDistanceAvx2(a, b, n);
#endif
  return (Eigen::Map<const Eigen::VectorXf>(a, n) -
          Eigen::Map<const Eigen::VectorXf>(b, n))
      .squaredNorm();
}

}  // namespace internal
}  // namespace mugshot
