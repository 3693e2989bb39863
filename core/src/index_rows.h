// The stored rows of a VfhIndex (index.cc) that every search strategy reads:
// the descriptors, their square roots and logarithms, ids and tombstones,
// and the exact distance of a query to one row. Private to mugshot_core.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <unordered_map>
#include <vector>

#include "mugshot/core/metrics.h"
#include "sync.h"

namespace mugshot {
namespace internal {

// A row-major float matrix whose storage never moves once allocated: FLANN
// keeps raw row pointers. Growing past capacity allocates a bigger block and
// the caller must drop every kd-tree over it (IndexStrategy::RowAdded and
// StorageMoved say when). Append, Reserve and Gather throw std::bad_alloc
// when out of memory. Not thread-safe: the index's locks guard it.
class Matrix {
 public:
  explicit Matrix(int dim) : dim_(dim) {}
  std::size_t rows() const { return rows_; }
  std::size_t capacity() const { return capacity_; }
  float* row(std::size_t r) { return data_.get() + r * dim_; }
  const float* row(std::size_t r) const { return data_.get() + r * dim_; }
  float* data() { return data_.get(); }
  const float* data() const { return data_.get(); }

  // Returns true if the storage moved.
  bool Append(const float* v);

  // Returns true if the storage moved.
  bool Reserve(std::size_t rows);

  void Clear() {
    data_.reset();
    rows_ = 0;
    capacity_ = 0;
  }

  // In place: row i becomes the old row order[i], rows() becomes
  // order.size(); rows not in order are dropped. order must hold distinct
  // row numbers below rows(). The storage does not move (a copy into a new
  // block would first-touch another 250 MB at 100k views), so FLANN trees
  // over it must still be dropped: their rows changed.
  void Gather(const std::vector<uint32_t>& order);

 private:
  struct Free {
    void operator()(float* p) const;
  };
  using Storage = std::unique_ptr<float[], Free>;

  static Storage Allocate(std::size_t floats);
  void Reallocate(std::size_t cap);

  int dim_;
  std::size_t rows_ = 0;
  std::size_t capacity_ = 0;
  Storage data_;
};

// The index's rows: row r holds the descriptor of ids[r]. Owns copies of
// every added descriptor. Not thread-safe by itself: VfhIndex changes the
// rows only under its exclusive lock, and searches read them under its
// shared lock; tree_mu additionally guards the structures built lazily
// during a search (log_values here, and each strategy's own).
struct IndexRows {
  explicit IndexRows(int d) : dim(d), values(d), sqrt_values(d) {}

  const int dim;

  // Guards creation/destruction of the lazily built structures while a
  // search holds only the shared lock. They are mutated (grown, points
  // removed) only under the exclusive lock, when no search runs.
  mutable Mutex tree_mu;
  // Row r holds the descriptor of ids[r]; dead rows (removed) stay in place
  // until compaction so that FLANN's row numbers remain valid.
  Matrix values;
  // Per-row sqrt of the values: it turns Bhattacharyya into a dot product
  // and is the space of the clustered search.
  Matrix sqrt_values;
  // Per-row ln of the values, turning KL into sum p (ln p - ln q) without a
  // transcendental per bin and row in the exact scan. Only kept while the
  // index is small enough for exact scans (built on the first exact KL
  // search, extended by Add, dropped above exact_search_max): above it only
  // the <= max(rerank, 4k) re-ranked rows need it, computed on the fly,
  // which saves 1.2 KB per view. Created under tree_mu (BuildLogs), then
  // read without it while the shared lock is held: it is reset only under
  // the exclusive lock, so it carries no GUARDED_BY.
  mutable std::unique_ptr<Matrix> log_values;
  std::vector<int64_t> ids;
  std::vector<char> dead;
  std::unordered_map<int64_t, std::size_t> row_of;
  std::size_t dead_count = 0;

  // ln of each of the dim values at v into out; -inf where a value is 0.
  static void LogRow(const float* v, int dim, float* out);

  // Builds log_values for every row.
  void BuildLogs() const REQUIRES(tree_mu);

  std::size_t live() const { return ids.size() - dead_count; }

  // Rebuilds the row-keyed storage with exactly the rows of `order`, row
  // order[i] becoming row i (no dead row may be listed). Everything else
  // keyed by row (log_values, the strategies' structures) is the caller's
  // to drop or renumber.
  void Permute(const std::vector<uint32_t>& order);

  // Exact distance of the query to row r, equal to HistogramDistance up to
  // float rounding (double accumulators throughout). q_sqrt and q_log hold
  // sqrt and ln of each query value (0 where the value is 0). KL reads
  // log_row, or log_values when null (which must then exist).
  float Exact(Metric m, const float* q, const std::vector<double>& q_sqrt,
              const std::vector<double>& q_log, std::size_t r,
              const float* log_row = nullptr) const;
};

}  // namespace internal
}  // namespace mugshot
