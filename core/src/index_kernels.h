// Dense float kernels of the clustered index (index_clusters.cc) and of
// the exact distances (index_rows.cc). Private to mugshot_core.
//
// The list build assigns every stored view to its nearest k-means centroid
// (at 100k views: 8 Lloyd passes over a 10k sample, then 100k rows, each
// against ~316 centroids of 308 floats, ~1.8e10 multiply-adds), and a probe
// takes one 308-float dot product per row it reads. Eigen compiles these for
// the build's baseline ISA (SSE2: four lanes, no fused multiply-add); on a
// CPU with AVX2 and FMA these kernels take eight lanes and fused
// multiply-adds, chosen at run time, so the binary still runs on any x86-64.
// Elsewhere (or when told to) they run portable code.
//
// Results: the fused kernels round differently from the portable ones (one
// rounding per multiply-add, another summation order), so a row whose two
// nearest centroids are within float rounding of each other may be listed
// under the other one. Either is a valid k-means assignment; the lists only
// decide what a probe reads first, and every returned distance is computed
// exactly afterwards (internal::IndexRows::Exact). Ties are broken towards the
// lowest centroid index on both paths.
//
// Thread-safety: every function is pure (reads its inputs, writes only its
// outputs); CentroidPanels is immutable after construction.
#pragma once

#include <cstddef>
#include <vector>

namespace mugshot {
namespace internal {

enum class KernelIsa {
  kBest,      // AVX2 + FMA when this CPU has both, else portable
  kPortable,  // the build's baseline ISA
};

// True iff kBest means AVX2 + FMA on this CPU.
bool HasAvx2Fma();

// The centroids (nlist x dim, row-major) and their half squared norms,
// re-laid for NearestCentroids: panel p holds centroids [16p, 16p + 16) as
// dim rows of 16 floats (19.7 KB at 308 dims: it stays in L1 while a block
// of rows streams past it). Padding centroids are zero with an infinite half
// norm, so they are never nearest. Copies its inputs; nlist, dim >= 1.
class CentroidPanels {
 public:
  CentroidPanels(const float* centroids, const float* half_norm2, int nlist,
                 int dim);
  int nlist() const { return nlist_; }
  int dim() const { return dim_; }
  int panels() const { return panels_; }
  const float* panel(int p) const {
    return data_.data() + static_cast<std::size_t>(p) * dim_ * kWidth;
  }
  const float* half_norm2(int p) const {
    return half_norm2_.data() + static_cast<std::size_t>(p) * kWidth;
  }
  const float* centroid(int j) const {
    return rows_.data() + static_cast<std::size_t>(j) * dim_;
  }
  float centroid_half_norm2(int j) const { return half_norm2_[j]; }

  static constexpr int kWidth = 16;

 private:
  int nlist_, dim_, panels_;
  std::vector<float> data_;        // panels x dim x kWidth
  std::vector<float> half_norm2_;  // panels x kWidth (padding: +inf)
  std::vector<float> rows_;        // the centroids as given, for kPortable
};

// out[i] = the j minimising half_norm2[j] - rows[i] . centroid[j] (i.e.
// |rows[i] - centroid[j]|^2, whose |rows[i]|^2 term is the same for every
// j), ties to the lowest j, for the m rows at `rows` (row-major, dim wide).
// Rows must be finite (a NaN row gets an unspecified index in [0, nlist)).
void NearestCentroids(const CentroidPanels& c, const float* rows, std::size_t m,
                      int* out, KernelIsa isa = KernelIsa::kBest);

// The exact scan's per-row distances between a query q and a stored row p
// of n bins, summed in double (the portable path in bin order, the AVX2
// path in four lanes: the same double sum up to its last bits, so the
// float results agree but for values on a float rounding boundary):
//   Chi2: sum over bins with q + p > 0 of (q - p)^2 / (q + p)
//   L1:   sum |q - p|;  L2 squared: sum (q - p)^2;  HIK: sum min(q, p)
double Chi2Sum(const float* q, const float* p, int n,
               KernelIsa isa = KernelIsa::kBest);
double L1Sum(const float* q, const float* p, int n,
             KernelIsa isa = KernelIsa::kBest);
double L2SquaredSum(const float* q, const float* p, int n,
                    KernelIsa isa = KernelIsa::kBest);
double MinSum(const float* q, const float* p, int n,
              KernelIsa isa = KernelIsa::kBest);
// KL(q || p) = sum over bins with q > 0 of q (ln q - ln p), from q_log[i] =
// ln q[i] (any finite value where q[i] = 0) and lp[i] = ln p[i]; +inf when
// some bin has q > 0 and p <= 0. Bhattacharyya coefficient: sum q_sqrt[i] *
// sp[i] (q_sqrt[i] = sqrt q[i], sp[i] = sqrt p[i]).
double KlSum(const float* q, const float* p, const double* q_log,
             const float* lp, int n, KernelIsa isa = KernelIsa::kBest);
double BhattacharyyaSum(const double* q_sqrt, const float* sp, int n,
                        KernelIsa isa = KernelIsa::kBest);

// sum a[i] * b[i] and sum (a[i] - b[i])^2 over [0, n), in float.
float Dot(const float* a, const float* b, int n,
          KernelIsa isa = KernelIsa::kBest);
float SquaredDistance(const float* a, const float* b, int n,
                      KernelIsa isa = KernelIsa::kBest);

}  // namespace internal
}  // namespace mugshot
