// VfhIndex (index.h): the stored rows, the locks, and the three search
// strategies behind internal::IndexStrategy (the exact scan, the clustered
// lists, the FLANN kd-tree forest). The methods here change the rows and
// tell every strategy; Search picks the strategy for the index's size.
#include "mugshot/core/index.h"

#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <cmath>
#include <exception>
#include <memory>
#include <numeric>
#include <string>
#include <utility>

#include "index_clusters.h"
#include "index_exact.h"
#include "index_kdtree.h"
#include "index_rows.h"
#include "index_strategy.h"

namespace mugshot {

using internal::Clusters;
using internal::RowMatrixXf;

// The rows (internal::IndexRows), the locks, and the strategies.
struct VfhIndex::Impl : internal::IndexRows {
  Impl(int d, Options o)
      : IndexRows(d),
        options(o),
        kdtree(o.kdtree_count, o.kdtree_checks),
        clusters(o.cluster_probes, o.rerank) {}

  const Options options;

  // Held exclusively by every change (Add, Remove, Reserve, Prepare,
  // ImportLists), shared by every search; a waiting change goes before
  // searches that arrive after it, so a steady stream of searches cannot
  // starve Add and Remove (sync.h).
  mutable internal::WriterPriorityMutex mu;

  // At most exact_search_max live views: `exact`. Above it the one
  // options.approximate names: `clusters` (kClusters) or `kdtree`
  // (kKdTree). Each builds its structure lazily; the other stays empty,
  // except lists that ImportLists installs whatever the option.
  internal::ExactScan exact;
  internal::KdTreeForest kdtree;
  internal::ClusteredSearch clusters;

  // Every strategy, in the order the rows' changes reach them.
  std::array<internal::IndexStrategy*, 3> strategies() {
    return {&exact, &kdtree, &clusters};
  }

  const internal::IndexStrategy& approximate() const {
    if (options.approximate == Options::Approximate::kClusters) {
      return clusters;
    }
    return kdtree;
  }

  // Drops every structure built over the rows (and the ln table); each is
  // rebuilt lazily. Call with mu held exclusively and tree_mu held.
  void DropAll() REQUIRES(tree_mu) {
    for (internal::IndexStrategy* s : strategies()) s->Drop();
    log_values.reset();
  }

  // Drops the dead rows, the live ones keeping their order.
  void Compact() REQUIRES(tree_mu) {
    std::vector<uint32_t> order;
    order.reserve(live());
    for (std::size_t r = 0; r < ids.size(); ++r) {
      if (!dead[r]) order.push_back(static_cast<uint32_t>(r));
    }
    Permute(order);
    DropAll();
  }

  // Renumbers the rows in the order of c's lists (dead rows dropped, as in
  // Compact), so a probe of the sqrt space reads each list's rows
  // contiguously from the shared matrices instead of gathering them from
  // all over ~250 MB (3.5x slower at 100k views). Call with mu held
  // exclusively and tree_mu held; every other structure keyed by row is
  // dropped (the installed lists too: Prepare and ImportLists replace
  // them).
  void Reorder(Clusters* c) REQUIRES(tree_mu) {
    std::vector<uint32_t> order;
    order.reserve(live());
    for (auto& list : c->rows) {
      for (uint32_t& r : list) {
        order.push_back(r);
        r = static_cast<uint32_t>(order.size() - 1);
      }
    }
    Permute(order);
    DropAll();
  }

  // Makes c the sqrt space's lists: renumbers the rows in its order
  // (Reorder), computes its raw-space means unless they came with it, and
  // installs it in `clusters`. Call with mu held exclusively and tree_mu
  // held. An exception (out of memory) drops every tree and list, leaving
  // an index that rebuilds them lazily, and comes back as INTERNAL.
  Status InstallClusters(std::unique_ptr<Clusters> c,
                         bool raw_centroids_known) REQUIRES(tree_mu) {
    try {
      Reorder(c.get());
      if (!raw_centroids_known) c->ComputeRawCentroids(values.data());
      clusters.Install(std::move(c));
    } catch (const std::exception& e) {
      DropAll();
      return InternalError(std::string("installing the clusters failed: ") +
                           e.what());
    }
    return OkStatus();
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
                                std::to_string(v.size()) +
                                " values, expected " + std::to_string(dim));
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
  internal::WriterLock lock(&impl_->mu);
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
    internal::MutexLock tl(&im.tree_mu);
    for (internal::IndexStrategy* strategy : im.strategies()) {
      strategy->RowAdded(im, row, moved);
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
    internal::MutexLock tl(&im.tree_mu);
    im.DropAll();
    return InternalError(std::string("index add failed: ") + e.what());
  }
  return OkStatus();
}

Status VfhIndex::Remove(int64_t id) {
  internal::WriterLock lock(&impl_->mu);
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
  internal::MutexLock tl(&im.tree_mu);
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
      im.DropAll();
    } else {
      for (internal::IndexStrategy* strategy : im.strategies()) {
        strategy->RowRemoved(row);
      }
    }
  } catch (const std::exception& e) {
    im.DropAll();
    return InternalError(std::string("index remove failed: ") + e.what());
  }
  return OkStatus();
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
  internal::WriterLock lock(&impl_->mu);
  Impl& im = *impl_;
  try {
    const bool moved = im.values.Reserve(views);
    im.sqrt_values.Reserve(views);
    im.ids.reserve(views);
    im.dead.reserve(views);
    im.row_of.reserve(views);
    if (moved) {
      internal::MutexLock tl(&im.tree_mu);
      for (internal::IndexStrategy* strategy : im.strategies()) {
        strategy->StorageMoved();
      }
    }
  } catch (const std::exception&) {
    // Only a hint: Add grows the storage itself.
  }
}

StatusOr<std::vector<float>> VfhIndex::Descriptor(int64_t id) const {
  internal::ReaderLock lock(&impl_->mu);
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
  internal::ReaderLock lock(&impl_->mu);
  // The lists may be built by another reader under tree_mu (the fallback
  // in ClusteredSearch::Search), so they are read under tree_mu too.
  internal::MutexLock tl(&impl_->tree_mu);
  return impl_->live() > impl_->options.exact_search_max &&
         !impl_->clusters.lists();
}

Status VfhIndex::Prepare() const {
  // Built under the exclusive lock, because the build also reorders the
  // rows (Impl::Reorder); concurrent searches wait for it instead of each
  // building.
  if (!NeedsLists()) return OkStatus();
  internal::WriterLock lock(&impl_->mu);
  Impl& im = *impl_;
  internal::MutexLock tl(&im.tree_mu);
  if (im.live() > im.options.exact_search_max && !im.clusters.lists()) {
    std::unique_ptr<Clusters> c;
    try {
      c = internal::BuildClusters(im.sqrt_values.data(), im.dim, im.dead);
    } catch (const std::exception& e) {
      return InternalError(std::string("building the clusters failed: ") +
                           e.what());
    }
    return im.InstallClusters(std::move(c), /*raw_centroids_known=*/false);
  }
  return OkStatus();
}

std::optional<VfhIndex::Lists> VfhIndex::ExportLists() const {
  internal::ReaderLock lock(&impl_->mu);
  const Impl& im = *impl_;
  internal::MutexLock tl(&im.tree_mu);
  const Clusters* c = im.clusters.lists();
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
  internal::WriterLock lock(&impl_->mu);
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
  internal::MutexLock tl(&im.tree_mu);
  im.DropAll();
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

  internal::ReaderLock lock(&im.mu);
  std::vector<Neighbor> out;
  const std::size_t live = im.live();
  if (live == 0) return out;
  const std::size_t want = std::min(k, live);

  if (live <= im.options.exact_search_max) {
    return im.exact.Search(im, query, q_sqrt, q_log, want, metric, accept);
  }
  return im.approximate().Search(im, query, q_sqrt, q_log, want, metric,
                                 accept);
}

std::size_t VfhIndex::size() const {
  internal::ReaderLock lock(&impl_->mu);
  return impl_->live();
}

int VfhIndex::dim() const { return impl_->dim; }

}  // namespace mugshot
