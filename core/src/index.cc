#include "mugshot/core/index.h"

#include <flann/algorithms/dist.h>
#include <flann/algorithms/kdtree_index.h>
#include <flann/util/matrix.h>
#include <flann/util/params.h>
#include <sys/mman.h>

#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdlib>
#include <exception>
#include <limits>
#include <mutex>
#include <new>
#include <numeric>
#include <random>
#include <shared_mutex>
#include <string>
#include <unordered_map>
#include <unordered_set>
#include <utility>

#include "index_kernels.h"
#include "parallel.h"

namespace mugshot {
namespace {

// FLANN's KL_Divergence is called as distance(stored_point, query), i.e. it
// computes sum q ln(q / p) with q the stored point. Ours is sum p ln(p / q)
// with p the query, so the arguments are swapped here. accum_dist (the
// kd-tree's per-dimension bound, called as (query_value, split_value)) uses
// the generalised, non-negative term p ln(p/q) - p + q; its sum equals KL for
// normalised histograms and it never makes a branch look closer than it is.
struct QueryFirstKL {
  typedef bool is_kdtree_distance;
  typedef float ElementType;
  typedef float ResultType;

  template <typename Iterator1, typename Iterator2>
  ResultType operator()(Iterator1 stored, Iterator2 query, std::size_t size,
                        ResultType /*worst_dist*/ = -1) const {
    double result = 0.0;
    for (std::size_t i = 0; i < size; ++i) {
      const double p = query[i];
      const double q = stored[i];
      if (p <= 0.0) continue;
      if (q <= 0.0) return std::numeric_limits<float>::max();
      result += p * std::log(p / q);
    }
    return static_cast<float>(result);
  }

  template <typename U, typename V>
  ResultType accum_dist(const U& a, const V& b, int) const {
    const double p = a;
    const double q = b;
    if (p <= 0.0) return static_cast<float>(std::max(0.0, q));
    if (q <= 0.0) return std::numeric_limits<float>::max();
    return static_cast<float>(std::max(0.0, p * std::log(p / q) - p + q));
  }
};

// Metric families that share one kd-tree. For normalised histograms
// HIK = L1 / 2, and Bhattacharyya = -ln(1 - H^2 / 2) with H^2 the squared
// Hellinger distance FLANN computes, so both rank like their family's FLANN
// distance; the reported distance is always recomputed exactly.
enum Family { kFamL1 = 0, kFamL2, kFamHellinger, kFamChi2, kFamKL, kNumFamilies };

Family FamilyOf(Metric m) {
  switch (m) {
    case Metric::kL1:
    case Metric::kHIK:
      return kFamL1;
    case Metric::kL2:
      return kFamL2;
    case Metric::kBhattacharyya:
      return kFamHellinger;
    case Metric::kChi2:
      return kFamChi2;
    case Metric::kKL:
      return kFamKL;
  }
  return kFamL1;
}

// Type-erased FLANN kd-tree forest over rows of the index's matrix.
class Tree {
 public:
  virtual ~Tree() = default;
  // Makes rows [first, first + count) of `base` searchable; base must stay
  // valid until the tree is destroyed.
  virtual void AddRows(const float* base, std::size_t first,
                       std::size_t count) = 0;
  virtual void RemoveRow(std::size_t row) = 0;
  virtual std::vector<std::size_t> Search(const float* query, std::size_t k,
                                          int checks) const = 0;
};

template <typename Dist>
class FlannTree final : public Tree {
 public:
  FlannTree(float* base, std::size_t rows, int dim, int trees)
      : dim_(dim),
        index_(flann::Matrix<float>(base, rows, dim),
               flann::KDTreeIndexParams(trees)) {
    index_.buildIndex();
  }

  void AddRows(const float* base, std::size_t first,
               std::size_t count) override {
    if (count == 0) return;
    flann::Matrix<float> m(const_cast<float*>(base) + first * dim_, count,
                           dim_);
    // rebuild_threshold 0: grow the existing trees, never rebuild on Add.
    index_.addPoints(m, 0.0f);
  }

  void RemoveRow(std::size_t row) override { index_.removePoint(row); }

  std::vector<std::size_t> Search(const float* query, std::size_t k,
                                  int checks) const override {
    flann::Matrix<float> q(const_cast<float*>(query), 1, dim_);
    std::vector<std::vector<std::size_t>> indices;
    std::vector<std::vector<float>> dists;
    flann::SearchParams params(checks);
    params.cores = 1;
    index_.knnSearch(q, indices, dists, k, params);
    if (indices.empty()) return {};
    return indices[0];
  }

 private:
  int dim_;
  flann::KDTreeIndex<Dist> index_;
};

std::unique_ptr<Tree> MakeTree(Family f, float* base, std::size_t rows,
                               int dim, int trees) {
  switch (f) {
    case kFamL1:
      return std::make_unique<FlannTree<flann::L1<float>>>(base, rows, dim,
                                                           trees);
    case kFamL2:
      return std::make_unique<FlannTree<flann::L2<float>>>(base, rows, dim,
                                                           trees);
    case kFamHellinger:
      return std::make_unique<FlannTree<flann::HellingerDistance<float>>>(
          base, rows, dim, trees);
    case kFamChi2:
      return std::make_unique<FlannTree<flann::ChiSquareDistance<float>>>(
          base, rows, dim, trees);
    case kFamKL:
      return std::make_unique<FlannTree<QueryFirstKL>>(base, rows, dim, trees);
    case kNumFamilies:
      break;
  }
  return nullptr;
}

using RowMatrixXf =
    Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// Inverted file over one space (the sqrt vectors, or the raw ones for L2):
// k-means centroids, and per list the member row numbers and their squared
// norms. A probe gathers the rows from the index's own matrix: per-list
// copies of the vectors made the scan sequential but cost +1.2 KB per view
// and space (the memory target is 4 KB per view in all). Row numbers are
// those of the index's matrices; dead rows stay listed and are skipped.
struct Clusters {
  int dim = 0;
  RowMatrixXf centroids;      // nlist x dim
  Eigen::VectorXf half_norm2;  // 0.5 |c|^2
  // The centroids as internal::NearestCentroids reads them (CentroidsSet).
  std::unique_ptr<internal::CentroidPanels> panels;
  std::vector<std::vector<uint32_t>> rows;
  // Mean raw vector of each list's members when built (empty lists: 0):
  // L2 picks the same lists by these (see SearchClusters).
  RowMatrixXf raw_centroids;
  Eigen::VectorXf raw_half_norm2;

  void ComputeRawCentroids(const float* raw_rows) {
    raw_centroids = RowMatrixXf::Zero(nlist(), dim);
    for (int j = 0; j < nlist(); ++j) {
      Eigen::RowVectorXd sum = Eigen::RowVectorXd::Zero(dim);
      for (uint32_t r : rows[j]) {
        sum += Eigen::Map<const Eigen::RowVectorXf>(
                   raw_rows + std::size_t(r) * dim, dim)
                   .cast<double>();
      }
      if (!rows[j].empty()) {
        raw_centroids.row(j) = (sum / double(rows[j].size())).cast<float>();
      }
    }
    raw_half_norm2 = 0.5f * raw_centroids.rowwise().squaredNorm();
  }

  int nlist() const { return static_cast<int>(centroids.rows()); }

  // After `centroids` changed: their half norms and kernel layout.
  void CentroidsSet() {
    half_norm2 = 0.5f * centroids.rowwise().squaredNorm();
    panels = std::make_unique<internal::CentroidPanels>(
        centroids.data(), half_norm2.data(), nlist(), dim);
  }

  void Insert(int list, uint32_t row, const float* /*s*/) {
    rows[list].push_back(row);
  }

  void AddRow(uint32_t row, const float* s) {
    int list = 0;
    // argmin |c|^2 / 2 - x.c  ==  argmin |x - c|^2 (L2 in sqrt space)
    internal::NearestCentroids(*panels, s, 1, &list);
    Insert(list, row, s);
  }
};

// Nearest centroid of each of the m rows at `rows` (row-major, c.dim wide)
// into out[0, m), in contiguous chunks over internal::BulkThreads() (the
// same answer as one thread: each row's argmin is its own).
void AssignRows(const Clusters& c, const float* rows, std::size_t m,
                std::vector<int>* out) {
  out->resize(m);
  internal::ParallelChunks(
      m, 2048, [&](std::size_t, std::size_t begin, std::size_t end) {
        internal::NearestCentroids(*c.panels, rows + begin * c.dim, end - begin,
                                   out->data() + begin);
      });
}

// Lloyd's k-means on a fixed-seed sample of the live rows, then every live
// row assigned; about sqrt(N) lists so a list holds about sqrt(N) rows.
std::unique_ptr<Clusters> BuildClusters(const float* space_rows, int dim,
                                        const std::vector<char>& dead) {
  std::vector<uint32_t> live;
  for (std::size_t r = 0; r < dead.size(); ++r) {
    if (!dead[r]) live.push_back(static_cast<uint32_t>(r));
  }
  auto c = std::make_unique<Clusters>();
  c->dim = dim;
  const std::size_t n = live.size();
  const int nlist = static_cast<int>(std::clamp<double>(
      std::round(std::sqrt(double(n))), 1.0, 2048.0));
  std::mt19937 rng(0x76666869u);  // fixed: the same lists every build
  std::vector<uint32_t> sample = live;
  std::shuffle(sample.begin(), sample.end(), rng);
  sample.resize(std::min<std::size_t>(n, std::size_t(32) * nlist));
  RowMatrixXf x(sample.size(), dim);
  for (std::size_t i = 0; i < sample.size(); ++i) {
    x.row(i) = Eigen::Map<const Eigen::RowVectorXf>(
        space_rows + std::size_t(sample[i]) * dim, dim);
  }
  c->centroids = x.topRows(nlist);
  std::vector<int> assign;
  for (int iter = 0; iter < 8; ++iter) {
    c->CentroidsSet();
    AssignRows(*c, x.data(), sample.size(), &assign);
    RowMatrixXf sum = RowMatrixXf::Zero(nlist, dim);
    std::vector<int> count(nlist, 0);
    for (std::size_t i = 0; i < sample.size(); ++i) {
      sum.row(assign[i]) += x.row(i);
      ++count[assign[i]];
    }
    for (int j = 0; j < nlist; ++j) {
      // An empty list keeps its centroid (it may attract rows added later).
      if (count[j] > 0) c->centroids.row(j) = sum.row(j) / float(count[j]);
    }
  }
  c->CentroidsSet();
  c->rows.assign(nlist, {});
  // Every row (dead ones too, then skipped): contiguous blocks.
  AssignRows(*c, space_rows, dead.size(), &assign);
  for (std::size_t r = 0; r < dead.size(); ++r) {
    if (dead[r]) continue;
    c->Insert(assign[r], static_cast<uint32_t>(r), space_rows + r * dim);
  }
  // Doubling left up to half of each list unused.
  for (int j = 0; j < nlist; ++j) {
    c->rows[j].shrink_to_fit();
  }
  return c;
}

// A row-major float matrix whose storage never moves once allocated: FLANN
// keeps raw row pointers. Growing past capacity allocates a bigger block and
// the caller must drop every tree (they are rebuilt lazily by Search).
class Matrix {
 public:
  explicit Matrix(int dim) : dim_(dim) {}
  std::size_t rows() const { return rows_; }
  std::size_t capacity() const { return capacity_; }
  float* row(std::size_t r) { return data_.get() + r * dim_; }
  const float* row(std::size_t r) const { return data_.get() + r * dim_; }
  float* data() { return data_.get(); }

  // Returns true if the storage moved.
  bool Append(const float* v) {
    bool moved = false;
    if (rows_ == capacity_) {
      Reallocate(std::max<std::size_t>(64, capacity_ * 2));
      moved = true;
    }
    std::copy(v, v + dim_, row(rows_));
    ++rows_;
    return moved;
  }

  // Returns true if the storage moved.
  bool Reserve(std::size_t rows) {
    if (rows <= capacity_) return false;
    Reallocate(rows);
    return true;
  }

  void Clear() {
    data_.reset();
    rows_ = 0;
    capacity_ = 0;
  }

  // In place: row i becomes the old row order[i], rows() becomes
  // order.size(); rows not in order are dropped. order must hold distinct
  // row numbers below rows(). The storage does not move (a copy into a new
  // block first-touched another 250 MB at 100k views), so FLANN trees over
  // it must still be dropped: their rows changed.
  void Gather(const std::vector<uint32_t>& order) {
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

 private:
  struct Free {
    void operator()(float* p) const { std::free(p); }
  };
  using Storage = std::unique_ptr<float[], Free>;

  // Blocks of 2 MB and more are 2 MB-aligned and advised as transparent
  // huge pages: first touching the ~250 MB of a 100k-view load in 4 KB
  // pages was a fifth of the cold start on a VM, in page faults alone.
  // Throws std::bad_alloc, as new[] did.
  static Storage Allocate(std::size_t floats) {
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

  void Reallocate(std::size_t cap) {
    Storage next = Allocate(cap * dim_);
    if (rows_ > 0) std::copy(data_.get(), data_.get() + rows_ * dim_,
                             next.get());
    data_ = std::move(next);
    capacity_ = cap;
  }

  int dim_;
  std::size_t rows_ = 0;
  std::size_t capacity_ = 0;
  Storage data_;
};

}  // namespace

struct VfhIndex::Impl {
  Impl(int d, Options o) : dim(d), options(o), values(d), sqrt_values(d) {}

  const int dim;
  const Options options;

  // glibc's rwlock prefers readers, so a steady stream of searches would
  // starve Add/Remove. Writers hold `turnstile` while they wait for `mu`;
  // readers pass through it first, so they queue behind a waiting writer.
  mutable std::mutex turnstile;
  mutable std::shared_mutex mu;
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
  // which saves 1.2 KB per view. Same locking as the clusters.
  mutable std::unique_ptr<Matrix> log_values;
  std::vector<int64_t> ids;
  std::vector<char> dead;
  std::unordered_map<int64_t, std::size_t> row_of;
  std::size_t dead_count = 0;

  // Lazily built trees; tree_mu guards creation/destruction while Search
  // only holds the shared lock. Trees are mutated (grown, points removed)
  // only under the exclusive lock, when no Search runs.
  mutable std::mutex tree_mu;
  mutable std::array<std::unique_ptr<Tree>, kNumFamilies> trees;
  // Lazily built inverted file (Options::Approximate::kClusters), same
  // locking as the trees. It holds row numbers, not pointers, so it survives
  // the matrices moving; compaction renumbers rows and drops it.
  // [0]: sqrt space, probed for every metric (rows stored in its list
  // order, see Reorder); [1] is no longer built (it was the raw space for
  // L2) and stays empty.
  mutable std::array<std::unique_ptr<Clusters>, 2> clusters;

  void DropClusters() {
    for (auto& c : clusters) c.reset();
    log_values.reset();
  }

  static void LogRow(const float* v, int dim, float* out) {
    for (int i = 0; i < dim; ++i) {
      out[i] = v[i] > 0.0f ? static_cast<float>(std::log(double(v[i])))
                           : -std::numeric_limits<float>::infinity();
    }
  }

  // Builds log_values for every row; call with tree_mu held.
  void BuildLogs() const {
    auto m = std::make_unique<Matrix>(dim);
    m->Reserve(values.rows());
    std::vector<float> l(dim);
    for (std::size_t r = 0; r < values.rows(); ++r) {
      LogRow(values.row(r), dim, l.data());
      m->Append(l.data());
    }
    log_values = std::move(m);
  }

  std::size_t live() const { return ids.size() - dead_count; }

  void DropTrees() {
    for (auto& t : trees) t.reset();
  }

  // Rebuilds the row-keyed storage with exactly the rows of `order`, row
  // order[i] becoming row i (no dead row may be listed). Drops the trees,
  // which are keyed by row; the caller drops or renumbers the rest.
  void Permute(const std::vector<uint32_t>& order) {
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
    DropTrees();
  }

  void Compact() {
    std::vector<uint32_t> order;
    order.reserve(live());
    for (std::size_t r = 0; r < ids.size(); ++r) {
      if (!dead[r]) order.push_back(static_cast<uint32_t>(r));
    }
    Permute(order);
    DropClusters();
  }

  // Renumbers the rows in the order of c's lists (dead rows dropped, as in
  // Compact), so a probe of the sqrt space reads each list's rows
  // contiguously from the shared matrices instead of gathering them from
  // all over ~250 MB (3.5x slower at 100k views). Call with mu held
  // exclusively; other structures keyed by row are dropped.
  void Reorder(Clusters* c) {
    std::vector<uint32_t> order;
    order.reserve(live());
    for (auto& list : c->rows) {
      for (uint32_t& r : list) {
        order.push_back(r);
        r = static_cast<uint32_t>(order.size() - 1);
      }
    }
    Permute(order);
    clusters[1].reset();
    log_values.reset();
  }

  // Makes c the sqrt space's lists: renumbers the rows in its order
  // (Reorder), computes its raw-space means unless they came with it, and
  // installs it as clusters[0]. Call with mu held exclusively and tree_mu
  // held. An exception (out of memory) drops every tree and list, leaving
  // an index that rebuilds them lazily, and comes back as INTERNAL.
  Status InstallClusters(std::unique_ptr<Clusters> c,
                         bool raw_centroids_known) {
    try {
      Reorder(c.get());
      if (!raw_centroids_known) c->ComputeRawCentroids(values.data());
      clusters[0] = std::move(c);
    } catch (const std::exception& e) {
      DropTrees();
      DropClusters();
      return InternalError(std::string("installing the clusters failed: ") +
                           e.what());
    }
    return OkStatus();
  }

  std::vector<Neighbor> SearchClusters(const Clusters& cl,
                                       const std::vector<float>& query,
                                       const std::vector<double>& q_sqrt,
                                       const std::vector<double>& q_log,
                                       std::size_t want, Metric metric,
                                       const VfhIndex::Filter* accept) const;

  // Exact distance of the query to row r, equal to HistogramDistance up to
  // float rounding (double accumulators throughout). KL reads log_row, or
  // log_values when null (which must then exist).
  float Exact(Metric m, const float* q, const std::vector<double>& q_sqrt,
              const std::vector<double>& q_log, std::size_t r,
              const float* log_row = nullptr) const {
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
        const double bc = internal::BhattacharyyaSum(
            q_sqrt.data(), sqrt_values.row(r), n_bins);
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
};

VfhIndex::VfhIndex(int dim) : VfhIndex(dim, Options()) {}
VfhIndex::VfhIndex(int dim, Options options)
    : impl_(std::make_unique<Impl>(dim, options)) {}
VfhIndex::~VfhIndex() = default;

namespace {

Status CheckVector(const std::vector<float>& v, int dim, const char* what) {
  if (static_cast<int>(v.size()) != dim) {
    return InvalidArgumentError(std::string(what) + " has " +
                                std::to_string(v.size()) + " values, expected " +
                                std::to_string(dim));
  }
  for (std::size_t i = 0; i < v.size(); ++i) {
    if (!std::isfinite(v[i]) || v[i] < 0.0f) {
      return InvalidArgumentError(std::string(what) + " value " +
                                  std::to_string(i) +
                                  " is negative or not finite");
    }
  }
  return OkStatus();
}

}  // namespace

Status VfhIndex::Add(int64_t id, const std::vector<float>& descriptor) {
  MUGSHOT_RETURN_IF_ERROR(CheckVector(descriptor, impl_->dim, "descriptor"));
  std::vector<float> s(descriptor.size());
  for (std::size_t i = 0; i < descriptor.size(); ++i) {
    s[i] = std::sqrt(descriptor[i]);
  }
  std::unique_lock gate(impl_->turnstile);
  std::unique_lock lock(impl_->mu);
  gate.unlock();
  Impl& im = *impl_;
  if (im.row_of.count(id) != 0) {
    return AlreadyExistsError("descriptor id " + std::to_string(id) +
                              " already in the index");
  }
  const std::size_t row = im.ids.size();
  try {
    bool moved = im.values.Append(descriptor.data());
    im.sqrt_values.Append(s.data());
    im.ids.push_back(id);
    im.dead.push_back(0);
    im.row_of[id] = row;
    std::lock_guard tl(im.tree_mu);
    if (moved) {
      im.DropTrees();
    } else {
      for (auto& t : im.trees) {
        if (t) t->AddRows(im.values.data(), row, 1);
      }
    }
    if (im.clusters[0]) {
      im.clusters[0]->AddRow(static_cast<uint32_t>(row),
                             im.sqrt_values.row(row));
    }
    if (im.clusters[1]) {
      im.clusters[1]->AddRow(static_cast<uint32_t>(row), im.values.row(row));
    }
    if (im.log_values) {
      if (im.live() > im.options.exact_search_max) {
        im.log_values.reset();
      } else {
        std::vector<float> l(descriptor.size());
        Impl::LogRow(descriptor.data(), im.dim, l.data());
        im.log_values->Append(l.data());
      }
    }
  } catch (const std::exception& e) {
    // Leave a consistent state: the trees are rebuilt on demand.
    std::lock_guard tl(im.tree_mu);
    im.DropTrees();
    im.DropClusters();
    return InternalError(std::string("index add failed: ") + e.what());
  }
  return OkStatus();
}

Status VfhIndex::Remove(int64_t id) {
  std::unique_lock gate(impl_->turnstile);
  std::unique_lock lock(impl_->mu);
  gate.unlock();
  Impl& im = *impl_;
  auto it = im.row_of.find(id);
  if (it == im.row_of.end()) {
    return NotFoundError("descriptor id " + std::to_string(id) +
                         " not in the index");
  }
  const std::size_t row = it->second;
  im.row_of.erase(it);
  im.dead[row] = 1;
  ++im.dead_count;
  std::lock_guard tl(im.tree_mu);
  try {
    // Compaction copies every live row once; doing it only when half the
    // rows are dead keeps Remove amortised O(1).
    if (im.dead_count > 64 && im.dead_count * 2 > im.ids.size()) {
      im.Compact();
    } else if (im.live() == 0) {
      im.values.Clear();
      im.sqrt_values.Clear();
      im.ids.clear();
      im.dead.clear();
      im.dead_count = 0;
      im.DropTrees();
      im.DropClusters();
    } else {
      for (auto& t : im.trees) {
        if (t) t->RemoveRow(row);
      }
    }
  } catch (const std::exception& e) {
    im.DropTrees();
    im.DropClusters();
    return InternalError(std::string("index remove failed: ") + e.what());
  }
  return OkStatus();
}

// Inverted-file search (see Options::Approximate::kClusters). The proxy is
// a dot product: -sqrt(q).sqrt(x) ranks exactly like Bhattacharyya and
// Hellinger and, since every f-divergence is locally a multiple of the
// squared Hellinger distance, closely like chi2 and KL; L2 uses
// |x|^2 - 2 q.x, which ranks exactly like L2. The exact metric then orders
// the best max(rerank, 4k) proxy candidates.
std::vector<Neighbor> VfhIndex::Impl::SearchClusters(
    const Clusters& cl, const std::vector<float>& query,
    const std::vector<double>& q_sqrt, const std::vector<double>& q_log,
    std::size_t want, Metric metric, const VfhIndex::Filter* accept) const {
  const Impl& im = *this;
  const int dim = im.dim;
  const bool l2 = metric == Metric::kL2;
  const Matrix& space = l2 ? im.values : im.sqrt_values;
  // The query in the clusters' space.
  // The lists are chosen in sqrt space for every metric: the rows are
  // stored in that list order (Reorder), so a probe reads them
  // contiguously, and near-duplicate histograms are near in both spaces.
  // L2 then scores the raw rows of those lists by |x - q|^2 directly.
  Eigen::RowVectorXf qv(dim), qraw(dim);
  for (int i = 0; i < dim; ++i) {
    qv[i] = static_cast<float>(q_sqrt[i]);
    qraw[i] = query[i];
  }
  const int nlist = cl.nlist();
  // L2 picks the lists by their raw-space mean (the lists are a sqrt-space
  // partition, so this is a proxy: 12 probes by the sqrt centroids gave
  // recall@10 0.96 at 100k, 24 of them 0.9925 at 0.65 ms; see
  // docs/PERFORMANCE.md). Without raw means (never here) twice the probes.
  const bool raw_keys = l2 && cl.raw_centroids.rows() == nlist;
  // ... and a third more of them (12: recall 0.985 at 100k).
  const int base = std::min(im.options.cluster_probes, 1 << 20);
  const int probes =
      std::clamp(l2 ? (raw_keys ? base + base / 3 : 2 * base) : base, 1, nlist);
  // |c|^2 / 2 - q.c orders the lists as |q - c|^2 does.
  Eigen::VectorXf key(nlist);
  for (int j = 0; j < nlist; ++j) {
    key[j] = raw_keys
                 ? cl.raw_half_norm2[j] -
                       internal::Dot(cl.raw_centroids.row(j).data(),
                                     qraw.data(), dim)
                 : cl.half_norm2[j] - internal::Dot(cl.centroids.row(j).data(),
                                                    qv.data(), dim);
  }
  std::vector<int> order(nlist);
  std::iota(order.begin(), order.end(), 0);
  const std::size_t rerank = std::max(im.options.rerank, 4 * want);
  // With a filter the lists are visited in full order until enough accepted
  // candidates are held (see the header).
  if (accept) {
    std::sort(order.begin(), order.end(),
              [&](int a, int b) { return key[a] < key[b]; });
  } else {
    std::partial_sort(order.begin(), order.begin() + probes, order.end(),
                      [&](int a, int b) { return key[a] < key[b]; });
  }
  std::vector<std::pair<float, uint32_t>> cand;
  // With a filter: lists that held accepted rows count as probes.
  int useful = 0;
  for (int p = 0; p < nlist; ++p) {
    if (p >= probes &&
        (!accept || (useful >= probes && cand.size() >= rerank))) {
      break;
    }
    const std::size_t before = cand.size();
    const int j = order[p];
    const std::vector<uint32_t>& rows = cl.rows[j];
    for (std::size_t i = 0; i < rows.size(); ++i) {
      const uint32_t r = rows[i];
      if (im.dead[r]) continue;
      if (accept && !(*accept)(im.ids[r])) continue;
      // Rows are gathered from the shared matrix (see Clusters).
      if (i + 1 < rows.size()) {
        const char* next =
            reinterpret_cast<const char*>(space.row(rows[i + 1]));
        for (int b = 0; b < dim * 4; b += 256) __builtin_prefetch(next + b);
      }
      cand.emplace_back(
          l2 ? internal::SquaredDistance(space.row(r), qraw.data(), dim)
             : -internal::Dot(space.row(r), qv.data(), dim),
          r);
    }
    if (cand.size() > before) ++useful;
  }
  const std::size_t keep = std::min(cand.size(), rerank);
  std::nth_element(cand.begin(), cand.begin() + keep, cand.end());
  std::vector<Neighbor> out;
  out.reserve(keep);
  // KL needs ln x of the re-ranked rows only: computed here (vectorised)
  // unless the small-index cache exists.
  Eigen::ArrayXf log_row(metric == Metric::kKL ? dim : 0);
  for (std::size_t i = 0; i < keep; ++i) {
    const uint32_t r = cand[i].second;
    const float* lr = nullptr;
    if (metric == Metric::kKL && !im.log_values) {
      log_row = Eigen::Map<const Eigen::ArrayXf>(im.values.row(r), dim).log();
      lr = log_row.data();
    }
    out.push_back(
        {im.ids[r], im.Exact(metric, query.data(), q_sqrt, q_log, r, lr)});
  }
  std::sort(out.begin(), out.end(), [](const Neighbor& a, const Neighbor& b) {
    if (a.distance != b.distance) return a.distance < b.distance;
    return a.id < b.id;
  });
  if (out.size() > want) out.resize(want);
  return out;
}

StatusOr<std::vector<Neighbor>> VfhIndex::Search(
    const std::vector<float>& query, std::size_t k, Metric metric) const {
  return SearchImpl(query, k, metric, nullptr);
}

StatusOr<std::vector<Neighbor>> VfhIndex::Search(
    const std::vector<float>& query, std::size_t k, Metric metric,
    const Filter& accept) const {
  if (!accept) return SearchImpl(query, k, metric, nullptr);
  return SearchImpl(query, k, metric, &accept);
}

void VfhIndex::Reserve(std::size_t views) {
  std::unique_lock gate(impl_->turnstile);
  std::unique_lock lock(impl_->mu);
  gate.unlock();
  Impl& im = *impl_;
  try {
    const bool moved = im.values.Reserve(views);
    im.sqrt_values.Reserve(views);
    im.ids.reserve(views);
    im.dead.reserve(views);
    im.row_of.reserve(views);
    if (moved) {
      std::lock_guard tl(im.tree_mu);
      im.DropTrees();
    }
  } catch (const std::exception&) {
    // Only a hint: Add grows the storage itself.
  }
}

StatusOr<std::vector<float>> VfhIndex::Descriptor(int64_t id) const {
  { std::lock_guard gate(impl_->turnstile); }
  std::shared_lock lock(impl_->mu);
  const Impl& im = *impl_;
  auto it = im.row_of.find(id);
  if (it == im.row_of.end()) {
    return NotFoundError("descriptor id " + std::to_string(id) +
                         " not in the index");
  }
  const float* v = im.values.row(it->second);
  return std::vector<float>(v, v + im.dim);
}

bool VfhIndex::NeedsLists() const {
  if (impl_->options.approximate != Options::Approximate::kClusters) {
    return false;
  }
  { std::lock_guard gate(impl_->turnstile); }
  std::shared_lock lock(impl_->mu);
  // clusters[0] may be built by another reader under tree_mu (the fallback
  // in SearchImpl), so it is read under tree_mu too.
  std::lock_guard tl(impl_->tree_mu);
  return impl_->live() > impl_->options.exact_search_max && !impl_->clusters[0];
}

Status VfhIndex::Prepare() const {
  // Built under the exclusive lock, because the build also reorders the
  // rows (Impl::Reorder); concurrent searches wait for it instead of each
  // building.
  if (!NeedsLists()) return OkStatus();
  std::unique_lock gate(impl_->turnstile);
  std::unique_lock lock(impl_->mu);
  gate.unlock();
  Impl& im = *impl_;
  std::lock_guard tl(im.tree_mu);
  if (im.live() > im.options.exact_search_max && !im.clusters[0]) {
    std::unique_ptr<Clusters> c;
    try {
      c = BuildClusters(im.sqrt_values.data(), im.dim, im.dead);
    } catch (const std::exception& e) {
      return InternalError(std::string("building the clusters failed: ") +
                           e.what());
    }
    return im.InstallClusters(std::move(c), /*raw_centroids_known=*/false);
  }
  return OkStatus();
}

std::optional<VfhIndex::Lists> VfhIndex::ExportLists() const {
  { std::lock_guard gate(impl_->turnstile); }
  std::shared_lock lock(impl_->mu);
  const Impl& im = *impl_;
  std::lock_guard tl(im.tree_mu);
  const Clusters* c = im.clusters[0].get();
  if (c == nullptr) return std::nullopt;
  Lists out;
  out.centroids.assign(c->centroids.data(),
                       c->centroids.data() + c->centroids.size());
  out.raw_centroids.assign(c->raw_centroids.data(),
                           c->raw_centroids.data() + c->raw_centroids.size());
  out.sizes.reserve(c->rows.size());
  out.ids.reserve(im.live());
  for (const auto& list : c->rows) {
    uint32_t n = 0;
    for (uint32_t r : list) {
      if (im.dead[r]) continue;  // removed since: a build would not list it
      out.ids.push_back(im.ids[r]);
      ++n;
    }
    out.sizes.push_back(n);
  }
  return out;
}

Status VfhIndex::ImportLists(const Lists& lists) {
  const int dim = impl_->dim;
  const std::size_t nlist = lists.sizes.size();
  for (const std::vector<float>* c : {&lists.centroids, &lists.raw_centroids}) {
    if (nlist == 0 || c->size() != nlist * std::size_t(dim)) {
      return InvalidArgumentError(
          "lists: " + std::to_string(c->size()) + " centroid values for " +
          std::to_string(nlist) + " lists of " + std::to_string(dim));
    }
    for (float v : *c) {
      if (!std::isfinite(v)) {
        return InvalidArgumentError("lists: a centroid is not finite");
      }
    }
  }
  const uint64_t listed =
      std::accumulate(lists.sizes.begin(), lists.sizes.end(), uint64_t{0});
  if (listed != lists.ids.size()) {
    return InvalidArgumentError("lists: sizes add up to " +
                                std::to_string(listed) + ", not the " +
                                std::to_string(lists.ids.size()) + " ids");
  }
  std::unique_lock gate(impl_->turnstile);
  std::unique_lock lock(impl_->mu);
  gate.unlock();
  Impl& im = *impl_;
  if (lists.ids.size() != im.live()) {
    return InvalidArgumentError("lists: " + std::to_string(lists.ids.size()) +
                                " ids for " + std::to_string(im.live()) +
                                " stored views");
  }
  auto c = std::make_unique<Clusters>();
  c->dim = dim;
  c->centroids = Eigen::Map<const RowMatrixXf>(lists.centroids.data(),
                                               Eigen::Index(nlist), dim);
  c->CentroidsSet();
  c->raw_centroids = Eigen::Map<const RowMatrixXf>(lists.raw_centroids.data(),
                                                   Eigen::Index(nlist), dim);
  c->raw_half_norm2 = 0.5f * c->raw_centroids.rowwise().squaredNorm();
  c->rows.assign(nlist, {});
  std::vector<char> seen(im.ids.size(), 0);
  std::size_t next = 0;
  for (std::size_t j = 0; j < nlist; ++j) {
    c->rows[j].reserve(lists.sizes[j]);
    for (uint32_t i = 0; i < lists.sizes[j]; ++i, ++next) {
      const int64_t id = lists.ids[next];
      auto it = im.row_of.find(id);
      if (it == im.row_of.end()) {
        return InvalidArgumentError("lists: view " + std::to_string(id) +
                                    " is not stored");
      }
      if (seen[it->second]) {
        return InvalidArgumentError("lists: view " + std::to_string(id) +
                                    " is listed twice");
      }
      seen[it->second] = 1;
      c->rows[j].push_back(static_cast<uint32_t>(it->second));
    }
  }
  std::lock_guard tl(im.tree_mu);
  im.DropClusters();
  return im.InstallClusters(std::move(c), /*raw_centroids_known=*/true);
}

StatusOr<std::vector<Neighbor>> VfhIndex::SearchImpl(
    const std::vector<float>& query, std::size_t k, Metric metric,
    const Filter* accept) const {
  if (k == 0) return InvalidArgumentError("k must be at least 1");
  MUGSHOT_RETURN_IF_ERROR(CheckVector(query, impl_->dim, "query"));
  // The first clustered search of the sqrt space builds its lists under the
  // exclusive lock, because it also reorders the rows (Impl::Reorder);
  // concurrent searches wait for it instead of each building.
  MUGSHOT_RETURN_IF_ERROR(Prepare());
  const Impl& im = *impl_;
  const std::size_t n = static_cast<std::size_t>(im.dim);

  // Zero where the query's bin is 0 (the kernels rely on q_sqrt's zeros;
  // KlSum ignores q_log there).
  std::vector<double> q_sqrt(n), q_log(n);
  for (std::size_t i = 0; i < n; ++i) {
    if (query[i] > 0.0f) {
      q_sqrt[i] = std::sqrt(double(query[i]));
      q_log[i] = std::log(double(query[i]));
    }
  }

  { std::lock_guard gate(im.turnstile); }
  std::shared_lock lock(im.mu);
  std::vector<Neighbor> out;
  const std::size_t live = im.live();
  if (live == 0) return out;
  const std::size_t want = std::min(k, live);

  auto by_distance_then_id = [](const Neighbor& a, const Neighbor& b) {
    if (a.distance != b.distance) return a.distance < b.distance;
    return a.id < b.id;
  };

  if (live <= im.options.exact_search_max) {
    if (metric == Metric::kKL) {
      try {
        std::lock_guard tl(im.tree_mu);
        if (!im.log_values) im.BuildLogs();
      } catch (const std::exception& e) {
        return InternalError(std::string("building the ln table failed: ") +
                             e.what());
      }
    }
    out.reserve(live);
    for (std::size_t r = 0; r < im.ids.size(); ++r) {
      if (im.dead[r]) continue;
      if (accept && !(*accept)(im.ids[r])) continue;
      out.push_back(
          {im.ids[r], im.Exact(metric, query.data(), q_sqrt, q_log, r)});
    }
    const std::size_t n_out = std::min(want, out.size());
    std::partial_sort(out.begin(), out.begin() + n_out, out.end(),
                      by_distance_then_id);
    out.resize(n_out);
    return out;
  }

  if (im.options.approximate == Options::Approximate::kClusters) {
    const Clusters* cl = nullptr;
    try {
      std::lock_guard tl(im.tree_mu);
      // Every metric probes the sqrt-space lists (see SearchClusters);
      // normally built (and the rows reordered) at the top of SearchImpl,
      // here only after a failure there.
      auto& slot = im.clusters[0];
      if (!slot) {
        slot = BuildClusters(const_cast<Matrix&>(im.sqrt_values).data(),
                             im.dim, im.dead);
        slot->ComputeRawCentroids(const_cast<Matrix&>(im.values).data());
      }
      cl = slot.get();
    } catch (const std::exception& e) {
      return InternalError(std::string("building the clusters failed: ") +
                           e.what());
    }
    return im.SearchClusters(*cl, query, q_sqrt, q_log, want, metric, accept);
  }

  const Family fam = FamilyOf(metric);
  const Tree* tree = nullptr;
  try {
    std::lock_guard tl(im.tree_mu);
    auto& slot = im.trees[fam];
    if (!slot) {
      slot = MakeTree(fam, const_cast<Matrix&>(im.values).data(),
                      im.ids.size(), im.dim, im.options.kdtree_count);
      for (std::size_t r = 0; r < im.ids.size(); ++r) {
        if (im.dead[r]) slot->RemoveRow(r);
      }
    }
    tree = slot.get();
  } catch (const std::exception& e) {
    return InternalError(std::string("building the kd-tree failed: ") +
                         e.what());
  }
  std::vector<std::size_t> rows;
  try {
    rows = tree->Search(query.data(), want, im.options.kdtree_checks);
  } catch (const std::exception& e) {
    return InternalError(std::string("kd-tree search failed: ") + e.what());
  }
  out.reserve(rows.size());
  for (std::size_t r : rows) {
    if (r >= im.ids.size() || im.dead[r]) continue;
    if (accept && !(*accept)(im.ids[r])) continue;
    if (metric == Metric::kKL && !im.log_values) {
      Eigen::ArrayXf lr =
          Eigen::Map<const Eigen::ArrayXf>(im.values.row(r), im.dim).log();
      out.push_back({im.ids[r], im.Exact(metric, query.data(), q_sqrt, q_log, r,
                                         lr.data())});
      continue;
    }
    out.push_back(
        {im.ids[r], im.Exact(metric, query.data(), q_sqrt, q_log, r)});
  }
  std::sort(out.begin(), out.end(), by_distance_then_id);
  return out;
}

std::size_t VfhIndex::size() const {
  std::shared_lock lock(impl_->mu);
  return impl_->live();
}

int VfhIndex::dim() const { return impl_->dim; }

}  // namespace mugshot
