// The index's stored rows (index_rows.h): the matrices' storage, their
// renumbering, and the exact per-row distance.
#include "index_rows.h"

#include <sys/mman.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <new>
#include <utility>

#include "index_kernels.h"

namespace mugshot {
namespace internal {

bool Matrix::Append(const float* v) {
  bool moved = false;
  if (rows_ == capacity_) {
    Reallocate(std::max<std::size_t>(64, capacity_ * 2));
    moved = true;
  }
  std::copy(v, v + dim_, row(rows_));
  ++rows_;
  return moved;
}

bool Matrix::Reserve(std::size_t rows) {
  if (rows <= capacity_) return false;
  Reallocate(rows);
  return true;
}

void Matrix::Gather(const std::vector<uint32_t>& order) {
  const std::size_t n = rows_;
  // Completed to a permutation of all n rows: the dropped ones go last.
  std::vector<uint32_t> perm(order);
  {
    std::vector<char> used(n, 0);
    for (uint32_t r : order) used[r] = 1;
    for (std::size_t r = 0; r < n; ++r) {
      if (!used[r]) perm.push_back(static_cast<uint32_t>(r));
    }
  }
  // Cycle by cycle: position j takes row perm[j]; that row is still
  // unwritten when it is read, except the cycle's first (saved in tmp).
  std::vector<float> tmp(dim_);
  std::vector<char> done(n, 0);
  for (std::size_t i = 0; i < n; ++i) {
    if (done[i] || perm[i] == i) continue;
    std::copy(row(i), row(i) + dim_, tmp.begin());
    std::size_t j = i;
    for (;;) {
      done[j] = 1;
      const std::size_t k = perm[j];
      if (k == i) {
        std::copy(tmp.begin(), tmp.end(), row(j));
        break;
      }
      std::copy(row(k), row(k) + dim_, row(j));
      j = k;
    }
  }
  rows_ = order.size();
}

void Matrix::Free::operator()(float* p) const { std::free(p); }

// Blocks of 2 MB and more are 2 MB-aligned and advised as transparent
// huge pages: first touching the ~250 MB of a 100k-view load in 4 KB
// pages costs a fifth of the cold start on a VM, in page faults alone.
// Throws std::bad_alloc, as new[] does.
Matrix::Storage Matrix::Allocate(std::size_t floats) {
  constexpr std::size_t kHuge = std::size_t(2) << 20;
  const std::size_t bytes = std::max<std::size_t>(1, floats * sizeof(float));
  void* p = nullptr;
  if (bytes >= kHuge) {
    const std::size_t rounded = (bytes + kHuge - 1) / kHuge * kHuge;
    if (posix_memalign(&p, kHuge, rounded) != 0) p = nullptr;
#ifdef MADV_HUGEPAGE
    // Only advice: without THP the block is ordinary pages.
    if (p) (void)madvise(p, rounded, MADV_HUGEPAGE);
#endif
  } else {
    p = std::malloc(bytes);
  }
  if (!p) throw std::bad_alloc();
  return Storage(static_cast<float*>(p));
}

void Matrix::Reallocate(std::size_t cap) {
  Storage next = Allocate(cap * dim_);
  if (rows_ > 0) std::copy(data_.get(), data_.get() + rows_ * dim_, next.get());
  data_ = std::move(next);
  capacity_ = cap;
}

void IndexRows::LogRow(const float* v, int dim, float* out) {
  for (int i = 0; i < dim; ++i) {
    out[i] = v[i] > 0.0f ? static_cast<float>(std::log(double(v[i])))
                         : -std::numeric_limits<float>::infinity();
  }
}

void IndexRows::BuildLogs() const {
  auto m = std::make_unique<Matrix>(dim);
  m->Reserve(values.rows());
  std::vector<float> l(dim);
  for (std::size_t r = 0; r < values.rows(); ++r) {
    LogRow(values.row(r), dim, l.data());
    m->Append(l.data());
  }
  log_values = std::move(m);
}

void IndexRows::Permute(const std::vector<uint32_t>& order) {
  std::vector<int64_t> new_ids;
  new_ids.reserve(order.size());
  row_of.clear();
  row_of.reserve(order.size());
  for (const uint32_t r : order) {
    row_of[ids[r]] = new_ids.size();
    new_ids.push_back(ids[r]);
  }
  values.Gather(order);
  sqrt_values.Gather(order);
  ids = std::move(new_ids);
  dead.assign(ids.size(), 0);
  dead_count = 0;
}

float IndexRows::Exact(Metric m, const float* q,
                       const std::vector<double>& q_sqrt,
                       const std::vector<double>& q_log, std::size_t r,
                       const float* log_row) const {
  const float* p = values.row(r);
  const int n_bins = dim;
  switch (m) {
    case Metric::kL1:
      return static_cast<float>(internal::L1Sum(q, p, n_bins));
    case Metric::kL2:
      return static_cast<float>(
          std::sqrt(internal::L2SquaredSum(q, p, n_bins)));
    case Metric::kHIK:
      return static_cast<float>(1.0 - internal::MinSum(q, p, n_bins));
    case Metric::kChi2:
      return static_cast<float>(internal::Chi2Sum(q, p, n_bins));
    case Metric::kBhattacharyya: {
      const double bc =
          internal::BhattacharyyaSum(q_sqrt.data(), sqrt_values.row(r), n_bins);
      if (bc <= 0.0) return std::numeric_limits<float>::infinity();
      return static_cast<float>(-std::log(bc));
    }
    case Metric::kKL: {
      const float* lp = log_row ? log_row : log_values->row(r);
      const double s = internal::KlSum(q, p, q_log.data(), lp, n_bins);
      if (std::isinf(s)) return std::numeric_limits<float>::infinity();
      return static_cast<float>(s);
    }
  }
  return std::numeric_limits<float>::quiet_NaN();
}

}  // namespace internal
}  // namespace mugshot
