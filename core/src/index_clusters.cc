// The clustered search of VfhIndex (index_clusters.h): the lists' k-means
// build, their upkeep as rows are added, and the probe.
#include "index_clusters.h"

#include <algorithm>
#include <cmath>
#include <exception>
#include <numeric>
#include <random>
#include <string>
#include <utility>

#include "parallel.h"

namespace mugshot {
namespace internal {
namespace {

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

}  // namespace

void Clusters::ComputeRawCentroids(const float* raw_rows) {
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

void Clusters::CentroidsSet() {
  half_norm2 = 0.5f * centroids.rowwise().squaredNorm();
  panels = std::make_unique<internal::CentroidPanels>(
      centroids.data(), half_norm2.data(), nlist(), dim);
}

void Clusters::AddRow(uint32_t row, const float* s) {
  int list = 0;
  // argmin |c|^2 / 2 - x.c  ==  argmin |x - c|^2 (L2 in sqrt space)
  internal::NearestCentroids(*panels, s, 1, &list);
  Insert(list, row, s);
}

std::unique_ptr<Clusters> BuildClusters(const float* space_rows, int dim,
                                        const std::vector<char>& dead) {
  std::vector<uint32_t> live;
  for (std::size_t r = 0; r < dead.size(); ++r) {
    if (!dead[r]) live.push_back(static_cast<uint32_t>(r));
  }
  auto c = std::make_unique<Clusters>();
  c->dim = dim;
  const std::size_t n = live.size();
  const int nlist = static_cast<int>(
      std::clamp<double>(std::round(std::sqrt(double(n))), 1.0, 2048.0));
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

void ClusteredSearch::RowAdded(const IndexRows& rows, std::size_t row,
                               bool /*moved*/) {
  if (lists_) {
    lists_->AddRow(static_cast<uint32_t>(row), rows.sqrt_values.row(row));
  }
}

StatusOr<std::vector<Neighbor>> ClusteredSearch::Search(
    const IndexRows& rows, const std::vector<float>& query,
    const std::vector<double>& q_sqrt, const std::vector<double>& q_log,
    std::size_t want, Metric metric, const VfhIndex::Filter* accept) const {
  const IndexRows& im = rows;
  const Clusters* cl = nullptr;
  try {
    internal::MutexLock tl(&im.tree_mu);
    // Every metric probes the sqrt-space lists (see SearchLists); normally
    // built (and the rows reordered) by VfhIndex::Prepare before the
    // search, here only when a writer dropped them or crossed
    // exact_search_max between Prepare and this search.
    auto& slot = lists_;
    if (!slot) {
      slot = BuildClusters(const_cast<Matrix&>(im.sqrt_values).data(), im.dim,
                           im.dead);
      slot->ComputeRawCentroids(const_cast<Matrix&>(im.values).data());
    }
    cl = slot.get();
  } catch (const std::exception& e) {
    return InternalError(std::string("building the clusters failed: ") +
                         e.what());
  }
  return SearchLists(im, *cl, query, q_sqrt, q_log, want, metric, accept);
}

// Inverted-file search (see Options::Approximate::kClusters). The proxy is
// a dot product: -sqrt(q).sqrt(x) ranks exactly like Bhattacharyya and
// Hellinger and, since every f-divergence is locally a multiple of the
// squared Hellinger distance, closely like chi2 and KL; L2 uses
// |x|^2 - 2 q.x, which ranks exactly like L2. The exact metric then orders
// the best max(rerank, 4k) proxy candidates.
std::vector<Neighbor> ClusteredSearch::SearchLists(
    const IndexRows& rows, const Clusters& cl, const std::vector<float>& query,
    const std::vector<double>& q_sqrt, const std::vector<double>& q_log,
    std::size_t want, Metric metric, const VfhIndex::Filter* accept) const {
  const IndexRows& im = rows;
  const int dim = im.dim;
  const bool l2 = metric == Metric::kL2;
  const Matrix& space = l2 ? im.values : im.sqrt_values;
  // The query in the clusters' space.
  // The lists are chosen in sqrt space for every metric: the rows are
  // stored in that list order (VfhIndex::Impl::Reorder), so a probe reads them
  // contiguously, and near-duplicate histograms are near in both spaces.
  // L2 then scores the raw rows of those lists by |x - q|^2 directly.
  Eigen::RowVectorXf qv(dim), qraw(dim);
  for (int i = 0; i < dim; ++i) {
    qv[i] = static_cast<float>(q_sqrt[i]);
    qraw[i] = query[i];
  }
  const int nlist = cl.nlist();
  // L2 picks the lists by their raw-space mean (the lists are a sqrt-space
  // partition, so this is a proxy: 12 probes by the sqrt centroids give
  // recall@10 0.96 at 100k, 24 of them 0.9925 at 0.65 ms; see
  // docs/PERFORMANCE.md). Without raw means (never here) twice the probes.
  const bool raw_keys = l2 && cl.raw_centroids.rows() == nlist;
  // ... and a third more of them (12: recall 0.985 at 100k).
  const int base = std::min(cluster_probes_, 1 << 20);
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
  const std::size_t rerank = std::max(rerank_, 4 * want);
  // With a filter the lists are visited in full order until enough accepted
  // candidates are held (see VfhIndex::Search in index.h).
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
    const std::vector<uint32_t>& members = cl.rows[j];
    for (std::size_t i = 0; i < members.size(); ++i) {
      const uint32_t r = members[i];
      if (im.dead[r]) continue;
      if (accept && !(*accept)(im.ids[r])) continue;
      // Rows are gathered from the shared matrix (see Clusters).
      if (i + 1 < members.size()) {
        const char* next =
            reinterpret_cast<const char*>(space.row(members[i + 1]));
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
  std::sort(out.begin(), out.end(), ByDistanceThenId);
  if (out.size() > want) out.resize(want);
  return out;
}

}  // namespace internal
}  // namespace mugshot
