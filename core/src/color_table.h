// The colour stage: the distance between two views' colour histograms, and
// the object-level colour distance (the nearest-coloured view of an object)
// with the table whose bound-pruned search makes it cheap. Private to
// mugshot_core.
#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <unordered_map>
#include <vector>

#include "classifier_internal.h"
#include "mugshot/core/classifier.h"
#include "mugshot/core/index.h"

namespace mugshot {
namespace internal {

// Colour distance: the mean over the three colour blocks of -ln(BC) (BC =
// Bhattacharyya coefficient), each block capped at -ln(1e-3); nullopt when it
// cannot be measured (no colour on a side or incompatible bin counts).
std::optional<float> ColorDistance(const ViewDescriptor& q,
                                   const ViewDescriptor& m);

// sqrt of every stored colour histogram, per object, as contiguous rows, so
// that an object-level colour distance (the minimum over the object's views
// of ColorDistance) costs one dot product per view and block instead of
// 3 bins square roots and 3 logs. Built once per model generation
// (BuildColorTable); the calibration asks for ~5 object-level distances per
// sampled view, each O(views of the object) without it.
// Thread-safety: immutable once built, shared read-only.
struct ColorTable {
  std::size_t bins = 0;  // per block; rows hold 3 * bins values
  // Members are grouped (nearest of evenly spaced seeds in sqrt space, then
  // the group mean as centre): rows of a group are contiguous, and per group
  // and block the radius max |sqrt(x_b) - c_b| bounds every member's
  // coefficient, BC_b(q, x) <= sqrt(q_b).c_b + |sqrt(q_b)| r_b (Cauchy-
  // Schwarz), hence its colour distance from below. ObjectColor visits the
  // groups by that bound and stops when no remaining member can be closer
  // than the best found (up to kColorBoundSlack), so its cost follows how
  // spread an object's colours are rather than how many views it has.
  struct Object {
    std::vector<int64_t> ids;
    std::vector<float> sqrt_rows;
    std::vector<float> centres;   // groups x (3 * bins)
    std::vector<float> radii;     // groups x 3
    std::vector<uint32_t> begin;  // groups + 1 offsets into ids
  };
  std::unordered_map<std::string, Object> objects;
};

// The table of store's views. bins comes from the first view with colour;
// views with another colour length are left out (ColorDistance: nullopt).
// An empty table (bins = 0) when no view has colour.
ColorTable BuildColorTable(const ModelStore& store);

// min over the views of `object` (which must be stored) that `visible`
// accepts (all when null) of ColorDistance(q, view); nullopt when none can
// be measured. table: store's colour table, or null for a plain scan of the
// object's views.
std::optional<float> ObjectColor(const ModelStore& store,
                                 const ViewDescriptor& q,
                                 const std::string& object,
                                 const VfhIndex::Filter* visible,
                                 const ColorTable* table);

}  // namespace internal
}  // namespace mugshot
