// The exact scan of VfhIndex (index.cc): every live row's distance with the
// requested metric. It answers while the index holds at most
// Options::exact_search_max views. Private to mugshot_core.
#pragma once

#include <cstddef>
#include <vector>

#include "index_strategy.h"

namespace mugshot {
namespace internal {

// Builds nothing over the rows but, for KL, the rows' ln table
// (IndexRows::log_values, kept up to date by VfhIndex). Thread-safety and
// arguments: see IndexStrategy. A filter only skips rows: the result is
// exact with or without one.
class ExactScan final : public IndexStrategy {
 public:
  StatusOr<std::vector<Neighbor>> Search(
      const IndexRows& rows, const std::vector<float>& query,
      const std::vector<double>& q_sqrt, const std::vector<double>& q_log,
      std::size_t want, Metric metric,
      const VfhIndex::Filter* accept) const override;
};

}  // namespace internal
}  // namespace mugshot
