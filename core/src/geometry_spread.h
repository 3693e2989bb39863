// The geometry stage: the noise-normalised distance between a query's
// height, major and minor extent and a stored view's, with the per-object
// robust spreads (SpreadTable) that widen its sigmas. Private to mugshot_core.
#pragma once

#include <cstddef>
#include <string>
#include <unordered_map>

#include "classifier_internal.h"
#include "mugshot/core/classifier.h"

namespace mugshot {
namespace internal {

// One object's geometry over its stored views, in millimetres.
struct Spread {
  // Robust spread (RobustSpreadMm) of height, major, minor; 0 for an object
  // of one view.
  float mm[3] = {0.0f, 0.0f, 0.0f};
  // Median of height, major, minor.
  float median_mm[3] = {0.0f, 0.0f, 0.0f};
  // Number of stored views of the object.
  std::size_t views = 0;
};

// Per object, the robust spread (RobustSpreadMm) of each dimension over its
// stored views. Built once per model generation (BuildSpreadTable): a
// median needs every value, which running sums cannot give.
// Thread-safety: immutable once built, shared read-only.
struct SpreadTable {
  std::unordered_map<std::string, Spread> objects;
};

// The spreads of every object of store.
SpreadTable BuildSpreadTable(const ModelStore& store);

// Fills the geometry fields of c (query minus model): the differences in mm
// and geometry_distance, sqrt(sum_i w_i (diff_i / sigma_i)^2 / sum_i w_i);
// 0 when one side's height is above a plane and the other's is not.
// spreads must hold m's object.
void FillGeometry(const ViewDescriptor& q, const ModelSet::View& m,
                  const SpreadTable& spreads, Candidate* c);

// True when stored view m lies more than kOutlierSigmas from its object's
// median in some dimension; sigma^2 = its depth noise^2 + the spread^2.
// Never for an object of fewer than kMinViewsForOutliers views.
bool IsGeometryOutlier(const ModelSet::View& m, const SpreadTable& spreads);

// Height sigma (mm) used in FillGeometry, for explanations.
float HeightSigmaMm(const ViewDescriptor& q, const ModelSet::View& m,
                    const SpreadTable& spreads);

}  // namespace internal
}  // namespace mugshot
