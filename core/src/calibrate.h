// The calibration of the classifier on its own stored views: the stage
// scales and weights, and the unknown-rejection thresholds, of one (metric,
// stages, k) (see classifier.h). Private to mugshot_core.
#pragma once

#include <cstdint>
#include <unordered_map>

#include "classifier_internal.h"
#include "color_table.h"
#include "geometry_spread.h"
#include "mugshot/core/classifier.h"

namespace mugshot {
namespace internal {

// A geometry mismatch of up to 3 sigma is never grounds for rejection: the
// floor of Calibration::t_geo, and of each candidate's height difference
// when Classify says whether height rules them all out.
inline constexpr double kMinGeometryThreshold = 3.0;

// The viewpoint fold (internal::TwoFolds) of every stored view of an object
// that has folds (>= kMinViewsForFolds views uploaded as a sequence,
// internal::LooksLikeSequence); views of other objects are absent. Built
// once per model generation (BuildFoldTable), like SpreadTable.
// Thread-safety: immutable once built, shared read-only.
struct FoldTable {
  std::unordered_map<int64_t, uint8_t> fold;
};

FoldTable BuildFoldTable(const ModelStore& store);

// Scales, weights and thresholds for (opt.metric, opt.stages, opt.k),
// measured on store's views (at most kMaxCalibrationViews of them, drawn
// with a fixed seed: the result is reproducible); folds, colors and spreads
// are store's tables of the same generation. Reads store only, on up to
// four threads (internal::ParallelChunks); the caller keeps it unchanged
// meanwhile. With fewer than two views the thresholds stay infinite.
Calibration Calibrate(const ModelStore& store, const ClassifyOptions& opt,
                      const FoldTable& folds, const ColorTable& colors,
                      const SpreadTable& spreads);

}  // namespace internal
}  // namespace mugshot
