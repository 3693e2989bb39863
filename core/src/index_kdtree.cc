// The FLANN kd-tree forest of VfhIndex (index_kdtree.h).
#include "index_kdtree.h"

#include <flann/algorithms/dist.h>
#include <flann/algorithms/kdtree_index.h>
#include <flann/util/matrix.h>
#include <flann/util/params.h>

#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <cmath>
#include <exception>
#include <limits>
#include <string>

namespace mugshot {
namespace internal {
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
enum Family {
  kFamL1 = 0,
  kFamL2,
  kFamHellinger,
  kFamChi2,
  kFamKL,
  kNumFamilies
};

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

std::unique_ptr<Tree> MakeTree(Family f, float* base, std::size_t rows, int dim,
                               int trees) {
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

}  // namespace

struct KdTreeForest::Forests {
  std::array<std::unique_ptr<Tree>, kNumFamilies> trees;
};

KdTreeForest::KdTreeForest(int trees, int checks)
    : tree_count_(trees),
      checks_(checks),
      forests_(std::make_unique<Forests>()) {}

KdTreeForest::~KdTreeForest() = default;

void KdTreeForest::RowAdded(const IndexRows& rows, std::size_t row,
                            bool moved) {
  if (moved) {
    Drop();
    return;
  }
  for (auto& t : forests_->trees) {
    if (t) t->AddRows(rows.values.data(), row, 1);
  }
}

void KdTreeForest::RowRemoved(std::size_t row) {
  for (auto& t : forests_->trees) {
    if (t) t->RemoveRow(row);
  }
}

void KdTreeForest::StorageMoved() { Drop(); }

void KdTreeForest::Drop() {
  for (auto& t : forests_->trees) t.reset();
}

StatusOr<std::vector<Neighbor>> KdTreeForest::Search(
    const IndexRows& stored, const std::vector<float>& query,
    const std::vector<double>& q_sqrt, const std::vector<double>& q_log,
    std::size_t want, Metric metric, const VfhIndex::Filter* accept) const {
  const IndexRows& im = stored;
  const Family fam = FamilyOf(metric);
  const Tree* tree = nullptr;
  try {
    internal::MutexLock tl(&im.tree_mu);
    auto& slot = forests_->trees[fam];
    if (!slot) {
      slot = MakeTree(fam, const_cast<Matrix&>(im.values).data(), im.ids.size(),
                      im.dim, tree_count_);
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
    rows = tree->Search(query.data(), want, checks_);
  } catch (const std::exception& e) {
    return InternalError(std::string("kd-tree search failed: ") + e.what());
  }
  std::vector<Neighbor> out;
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
  std::sort(out.begin(), out.end(), ByDistanceThenId);
  return out;
}

}  // namespace internal
}  // namespace mugshot
