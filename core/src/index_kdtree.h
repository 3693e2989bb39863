// The FLANN kd-tree forest of VfhIndex (index.cc,
// Options::Approximate::kKdTree). FLANN's types stay in index_kdtree.cc.
// Private to mugshot_core.
#pragma once

#include <cstddef>
#include <memory>
#include <vector>

#include "index_strategy.h"

namespace mugshot {
namespace internal {

// FLANN randomized kd-trees over the raw rows, one forest per family of
// metrics that rank alike (built on the first search of a family, grown by
// Add, points removed by Remove, dropped when the matrices move or the rows
// are renumbered). A search takes the k nearest by the family's FLANN
// distance within `checks` leaf visits, then re-ranks them with the exact
// metric; with a filter the rejected ones are dropped from those k, so it
// may return fewer. Thread-safety and arguments: see IndexStrategy.
class KdTreeForest final : public IndexStrategy {
 public:
  // trees, checks: VfhIndex::Options::kdtree_count and kdtree_checks.
  KdTreeForest(int trees, int checks);
  ~KdTreeForest() override;

  void RowAdded(const IndexRows& rows, std::size_t row, bool moved) override;
  void RowRemoved(std::size_t row) override;
  void StorageMoved() override;
  void Drop() override;
  StatusOr<std::vector<Neighbor>> Search(
      const IndexRows& rows, const std::vector<float>& query,
      const std::vector<double>& q_sqrt, const std::vector<double>& q_log,
      std::size_t want, Metric metric,
      const VfhIndex::Filter* accept) const override;

 private:
  struct Forests;  // one lazily built forest per metric family

  const int tree_count_;
  const int checks_;
  // Never null; its forests are built by Search under rows.tree_mu.
  const std::unique_ptr<Forests> forests_;
};

}  // namespace internal
}  // namespace mugshot
