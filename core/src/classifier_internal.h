// What the classifier's files share (classifier.cc, calibrate.cc,
// color_table.cc, geometry_spread.cc, prepared_snapshot.cc): the stored
// views of a ModelSet, the calibration figures, and the scoring of a query
// against the stored views (defined in classifier.cc). Private to
// mugshot_core.
#pragma once

#include <cstddef>
#include <cstdint>
#include <limits>
#include <map>
#include <string>
#include <unordered_map>
#include <vector>

#include "mugshot/core/classifier.h"
#include "mugshot/core/index.h"

namespace mugshot {
namespace internal {

struct ColorTable;
struct SpreadTable;

// The stored views of a ModelSet and the VFH index over them.
// Ownership: holds copies of the views; a view's VFH lives only in the index
// (View::descriptor.vfh is empty, see ModelSet::Add).
// Thread-safety: none of its own; ModelSet::Impl guards it with its mu (a
// WriterPriorityMutex). Its fields carry no GUARDED_BY: the calibration
// passes read them inside ParallelChunks' lambdas, on threads the analysis
// cannot follow, while the caller holds mu shared.
struct ModelStore {
  std::unordered_map<int64_t, ModelSet::View> views;
  // Ids of each object's views, ascending.
  std::map<std::string, std::vector<int64_t>> by_object;
  VfhIndex index{kVfhBins};
  // Bumped by every change; calibrations of older generations are stale.
  uint64_t generation = 1;
};

// The scales, weights and thresholds of one (metric, stages, k), measured on
// the stored views of one generation (Calibrate). A plain value: copied out
// of the cache for each Classify.
struct Calibration {
  // The generation of the ModelStore measured.
  uint64_t generation = 0;
  // Stage scales: the distance a typical same-object match has (see
  // Calibrate); finite and positive.
  double s_vfh = 1.0, s_geo = 1.0, s_col = 1.0;
  // Stage weights in [0, 1]: how often the stage prefers the right object
  // (see Calibrate). A stage that cannot tell objects apart on this
  // database (e.g. colour of uniformly grey objects) gets ~0.
  double w_geo = 1.0, w_col = 1.0;
  // Unknown-rejection thresholds, non-negative; infinite rejects nothing.
  double t_vfh = std::numeric_limits<double>::infinity();
  double t_geo = std::numeric_limits<double>::infinity();
  double t_col = std::numeric_limits<double>::infinity();
  double t_score = std::numeric_limits<double>::infinity();
};

inline bool UsesGeometry(Stages s) { return s != Stages::kVfh; }
inline bool UsesColor(Stages s) { return s == Stages::kVfhGeometryColor; }

// With geometry or colour on, the later stages re-rank a VFH shortlist
// of kShortlistFactor * k views and keep the best k. VFH alone cannot
// tell a small mug from a big one, so with few views per object the
// right object is often not among the plain 10 nearest at all.
std::size_t ShortlistSize(const ClassifyOptions& opt);

// Candidates for q (best score first), all stage distances filled.
// visible: the stored views q may be matched with (null = all); the
// calibration leaves out q itself and its neighbours (see Calibrate).
// spreads: the spread table (SpreadTable), required when opt.stages use
// geometry. colors: optional precomputed colour table (see ColorTable).
// known: optional kNN of q by opt.metric, ordered by (distance, id), used
// instead of a search when it holds enough visible views.
StatusOr<std::vector<Candidate>> Score(
    const ModelStore& store, const ViewDescriptor& q,
    const ClassifyOptions& opt, const Calibration& cal,
    const VfhIndex::Filter* visible, const SpreadTable* spreads,
    const ColorTable* colors = nullptr,
    const std::vector<Neighbor>* known = nullptr);

}  // namespace internal
}  // namespace mugshot
