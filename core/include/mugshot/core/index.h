// kNN index over VFH descriptors, behind our own interface so FLANN types
// stay out of every header.
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <vector>

#include "mugshot/core/metrics.h"
#include "mugshot/core/status.h"

namespace mugshot {

struct Neighbor {
  int64_t id = 0;
  float distance = 0.0f;  // HistogramDistance(metric, query, stored)
};

// Holds copies of the added descriptors (the index owns its memory): each
// as float values and their square roots (2 x 4 B per bin, ~2.5 KB per VFH
// view), plus ~8 B per view of list membership once the clustered path is
// built; ln values only while the index is at most exact_search_max.
//
// Search is exact (a linear scan with the requested metric) while the index
// holds at most Options::exact_search_max descriptors, because at a few
// thousand views that is a few milliseconds and always right. Above it the
// results are approximate (see Options::Approximate); reported distances are
// always the exact metric.
//
// Thread-safety: every method may be called concurrently. Search takes a
// shared lock, Add and Remove an exclusive one, so a Search sees the index
// either before or after an Add, never in between, and readers proceed while
// no writer holds the lock.
class VfhIndex {
 public:
  struct Options {
    // Up to this many live views every search scans them all: exact, and
    // at a few thousand views a few milliseconds.
    std::size_t exact_search_max = 4096;
    // How searches above exact_search_max run. Both report the exact
    // metric's distances; they differ in which neighbours they find and how
    // fast. Per top-10 search, median CPU time and recall@10 against an
    // exact scan (perturbed vfh-kitchen views, knn/mugshot = kClusters,
    // knn/mugshot_kdtree = kKdTree, default options), measured by
    //   knn_bench --benchmark_filter='knn/mugshot(_kdtree)?/.*/(10000|100000)$'
    //     --benchmark_min_time=0.05 --benchmark_repetitions=3
    //     --benchmark_report_aggregates_only=true
    //   views  metric  kClusters: CPU, recall   kKdTree: CPU, recall
    //   10k    chi2    0.051 ms, 1.00           0.36 ms, 0.73
    //   10k    KL      0.090 ms, 1.00           0.90 ms, 0.72
    //   10k    L2      0.068 ms, 1.00           0.22 ms, 0.79
    //   100k   chi2    0.24 ms, 1.00            0.47 ms, 0.43
    //   100k   KL      0.29 ms, 1.00            1.0 ms, 0.42
    //   100k   L2      0.32 ms, 0.99            0.35 ms, 0.57
    // kClusters: an inverted file over the sqrt (Hellinger) vectors: k-means
    // lists (about sqrt(N), built on first use with a fixed seed, the stored
    // rows then renumbered in list order so a list is contiguous; rows added
    // later join their nearest list), the cluster_probes nearest lists (to
    // sqrt(q)) scanned with a proxy (-sqrt(q).sqrt(x); |x - q|^2 for L2),
    // the best max(rerank, 4k) re-ranked with the exact metric.
    // kKdTree: FLANN randomized kd-trees over the raw vectors, kdtree_count
    // of them per family of metrics that rank alike (L1 and HIK, L2,
    // Bhattacharyya, chi2, KL; built on a family's first search, grown by
    // Add), searched for the k nearest within kdtree_checks leaf visits and
    // re-ranked with the exact metric; a filtered search drops the rejected
    // ids from those k, so it may return fewer. FLANN draws the trees'
    // splits at random: recall varies slightly from one build to the next.
    enum class Approximate { kClusters, kKdTree };
    // The search above exact_search_max.
    Approximate approximate = Approximate::kClusters;
    // kClusters: lists scanned per search (L2 scans a third more).
    int cluster_probes = 12;
    // kClusters: proxy candidates re-ranked exactly (at least 4k).
    std::size_t rerank = 64;
    // kKdTree: randomized trees per metric family.
    int kdtree_count = 4;
    // kKdTree: leaf visits per search (FLANN's SearchParams::checks).
    int kdtree_checks = 512;
  };

  explicit VfhIndex(int dim);
  VfhIndex(int dim, Options options);
  ~VfhIndex();
  VfhIndex(const VfhIndex&) = delete;
  VfhIndex& operator=(const VfhIndex&) = delete;

  // kInvalidArgument: wrong length or a non-finite/negative value.
  // kAlreadyExists: id already present.
  Status Add(int64_t id, const std::vector<float>& descriptor);
  // kNotFound: no such id.
  Status Remove(int64_t id);

  // Up to k neighbours, nearest first (ties by ascending id). An empty index
  // gives an empty vector. kInvalidArgument: wrong query length, NaN, k == 0.
  StatusOr<std::vector<Neighbor>> Search(const std::vector<float>& query,
                                         std::size_t k, Metric metric) const;

  // Search among the ids for which accept(id) is true only (e.g. the
  // nearest view of another object). Exact below exact_search_max; above it
  // the clustered path keeps probing lists (nearest first, beyond
  // cluster_probes) until cluster_probes lists held accepted rows and it
  // holds max(rerank, 4k) accepted candidates, so
  // the cost grows with how far the accepted rows lie (at worst a full
  // scan of dot products). accept is called under the index's shared lock,
  // from the calling thread only; it must not call back into the index.
  using Filter = std::function<bool(int64_t)>;
  StatusOr<std::vector<Neighbor>> Search(const std::vector<float>& query,
                                         std::size_t k, Metric metric,
                                         const Filter& accept) const;

  // Sizes the storage for `views` descriptors at once (a bulk load): no
  // doubling and re-copying of the matrices while they fill.
  void Reserve(std::size_t views);

  // The stored descriptor of id (a copy); kNotFound when absent.
  StatusOr<std::vector<float>> Descriptor(int64_t id) const;

  // Builds the clustered search's lists now if a search would build them
  // (Options::Approximate::kClusters above exact_search_max), so that no
  // Search pays for it. kInternal when the build fails (out of memory).
  Status Prepare() const;
  // True while a search would first build the lists.
  bool NeedsLists() const;

  // The clustered search's lists (Options::Approximate::kClusters), so that
  // a restart can take them back instead of running k-means again (seconds
  // at 100k views; see ModelSet::SavePrepared). centroids: sizes.size() rows
  // of dim() floats in the sqrt space; raw_centroids: as many, each list's
  // mean raw descriptor when it was built (L2 picks lists by them); ids:
  // every live id once, list by list (sizes[j] ids for list j), in their
  // stored order.
  struct Lists {
    std::vector<float> centroids;
    std::vector<float> raw_centroids;
    std::vector<uint32_t> sizes;
    std::vector<int64_t> ids;
  };
  // nullopt while the lists are not built (at most exact_search_max views,
  // or no search above it yet, or kKdTree).
  std::optional<Lists> ExportLists() const;
  // Replaces the lists (building none), renumbering the stored rows in
  // their order as a build would: searches then return exactly what they
  // returned in the index that exported them, given the same descriptors.
  // kInvalidArgument, changing nothing, unless the lists hold exactly the
  // live ids, each once, and dim()-wide finite centroids of both kinds.
  Status ImportLists(const Lists& lists);

  std::size_t size() const;
  int dim() const;

 private:
  StatusOr<std::vector<Neighbor>> SearchImpl(const std::vector<float>& query,
                                             std::size_t k, Metric metric,
                                             const Filter* accept) const;
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace mugshot
