// The exact scan of VfhIndex (index_exact.h).
#include "index_exact.h"

#include <algorithm>
#include <exception>
#include <string>

namespace mugshot {
namespace internal {

StatusOr<std::vector<Neighbor>> ExactScan::Search(
    const IndexRows& rows, const std::vector<float>& query,
    const std::vector<double>& q_sqrt, const std::vector<double>& q_log,
    std::size_t want, Metric metric, const VfhIndex::Filter* accept) const {
  const IndexRows& im = rows;
  if (metric == Metric::kKL) {
    try {
      internal::MutexLock tl(&im.tree_mu);
      if (!im.log_values) im.BuildLogs();
    } catch (const std::exception& e) {
      return InternalError(std::string("building the ln table failed: ") +
                           e.what());
    }
  }
  std::vector<Neighbor> out;
  out.reserve(im.live());
  for (std::size_t r = 0; r < im.ids.size(); ++r) {
    if (im.dead[r]) continue;
    if (accept && !(*accept)(im.ids[r])) continue;
    out.push_back(
        {im.ids[r], im.Exact(metric, query.data(), q_sqrt, q_log, r)});
  }
  const std::size_t n_out = std::min(want, out.size());
  std::partial_sort(out.begin(), out.begin() + n_out, out.end(),
                    ByDistanceThenId);
  out.resize(n_out);
  return out;
}

}  // namespace internal
}  // namespace mugshot
