// The one interface behind which VfhIndex (index.cc) keeps its search
// strategies: the exact scan (index_exact.h), the clustered lists
// (index_clusters.h) and the FLANN kd-tree forest (index_kdtree.h). Private
// to mugshot_core.
#pragma once

#include <cstddef>
#include <vector>

#include "index_rows.h"
#include "mugshot/core/index.h"
#include "mugshot/core/metrics.h"
#include "mugshot/core/status.h"

namespace mugshot {
namespace internal {

// Nearest first, ties by ascending id: the order of every search's result.
inline bool ByDistanceThenId(const Neighbor& a, const Neighbor& b) {
  if (a.distance != b.distance) return a.distance < b.distance;
  return a.id < b.id;
}

// One way of answering VfhIndex::Search over the rows of an IndexRows, with
// whatever structure it builds over them (lazily, keyed by row number, never
// by pointer unless it drops the structure when the storage moves).
// VfhIndex tells every strategy when the rows change, so each keeps its
// structure valid or drops it; it runs Search on the one that
// VfhIndex::Options selects for the index's size.
//
// Thread-safety: the hooks run under VfhIndex's exclusive lock with
// rows.tree_mu held; Search runs under the shared lock, concurrently with
// other searches, and takes rows.tree_mu itself to build or read a lazily
// built structure. The hooks may throw (std::bad_alloc, FLANN's
// exceptions); VfhIndex then calls Drop. A strategy with nothing built over
// the rows ignores the hooks.
class IndexStrategy {
 public:
  virtual ~IndexStrategy() = default;

  // Row `row` was appended to rows; moved: the matrices' storage moved.
  virtual void RowAdded(const IndexRows& /*rows*/, std::size_t /*row*/,
                        bool /*moved*/) {}
  // Row `row` was marked dead; it stays stored until compaction.
  virtual void RowRemoved(std::size_t /*row*/) {}
  // The matrices' storage moved; every row kept its number.
  virtual void StorageMoved() {}
  // The rows were renumbered or cleared, or a change failed half-way:
  // everything built over them goes.
  virtual void Drop() {}

  // Up to `want` neighbours of the query among the live rows (and, when
  // accept is non-null, the accepted ids only), in ByDistanceThenId order,
  // with the exact distance (IndexRows::Exact). q_sqrt and q_log: sqrt and
  // ln of each query value, 0 where the value is 0. want >= 1 and the rows
  // hold at least one live row. kInternal when building a structure or
  // searching it throws.
  virtual StatusOr<std::vector<Neighbor>> Search(
      const IndexRows& rows, const std::vector<float>& query,
      const std::vector<double>& q_sqrt, const std::vector<double>& q_log,
      std::size_t want, Metric metric,
      const VfhIndex::Filter* accept) const = 0;
};

}  // namespace internal
}  // namespace mugshot
