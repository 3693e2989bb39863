// The byte format of ModelSet::SavePrepared snapshots: what Prepare computed
// (the index's lists and the calibrations) for one set of views, tagged with
// the code that computed it. Private to mugshot_core.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "classifier_internal.h"
#include "mugshot/core/index.h"
#include "mugshot/core/status.h"

namespace mugshot {
namespace internal {

// One cached calibration and the options it is for.
struct PreparedCalibration {
  // Metric, Stages and k of the ClassifyOptions, as the cache keys them.
  int32_t metric = 0, stages = 0, k = 0;
  // Its figures; the generation is not stored (LoadPrepared sets it).
  Calibration cal;
};

// What a snapshot holds.
struct PreparedSnapshot {
  // The number of views it was computed for.
  uint64_t views = 0;
  // The index's lists, when they were built.
  std::optional<VfhIndex::Lists> lists;
  // The calibrations, in the order they were written.
  std::vector<PreparedCalibration> calibrations;
};

// The snapshot's bytes; dim is the lists' width (the index's dim()).
std::string EncodePrepared(const PreparedSnapshot& snapshot, int dim);

// The snapshot in bytes, checked as far as it can be without the views:
// kDataLoss when it is not one (truncated, corrupt, another byte order, a
// calibration out of range or for unknown options), kFailedPrecondition when
// other code wrote it, kInvalidArgument for lists of other than kVfhBins.
// The caller checks the view count and has the index check the lists.
StatusOr<PreparedSnapshot> DecodePrepared(std::string_view bytes);

}  // namespace internal
}  // namespace mugshot
