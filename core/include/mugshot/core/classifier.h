// The paper's meta-classifier: VFH kNN, then geometry, then colour.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "mugshot/core/descriptor.h"
#include "mugshot/core/metrics.h"
#include "mugshot/core/status.h"

namespace mugshot {

enum class Stages { kVfh, kVfhGeometry, kVfhGeometryColor };
// "vfh", "vfh+geometry", "vfh+geometry+color".
const char* StagesName(Stages s);
// The inverse of StagesName, case-insensitive, also accepting "vfh+geo",
// "vfh+geo+color", "vfh+geometry+colour" and "all"; nullopt for anything
// else (the same shape as ParseMetric).
std::optional<Stages> ParseStages(std::string_view name);

inline constexpr const char* kUnknownLabel = "unknown";

struct ClassifyOptions {
  Metric metric = Metric::kChi2;
  Stages stages = Stages::kVfhGeometryColor;
  int k = 10;  // VFH candidates passed to the later stages
  // When false, the best label is always returned, never "unknown".
  bool allow_unknown = true;
  // With allow_unknown, a label that passes every threshold but whose
  // confidence is below this comes back "unknown" (unknown_reason names
  // both). In [0, 1]; 0 = none. A robot that acts only on sure labels sets
  // it; the thresholds alone say only whether the object is like a known
  // one.
  float min_confidence = 0.0f;
};

// Evidence about one VFH candidate view.
struct Candidate {
  int64_t view_id = 0;
  std::string label;
  float vfh_distance = 0.0f;
  // Query minus model, millimetres (0 when the stage is off).
  float height_diff_mm = 0.0f;
  float major_diff_mm = 0.0f;
  float minor_diff_mm = 0.0f;
  // Noise-normalised geometry distance (dimensionless, ~1 = one sigma).
  float geometry_distance = 0.0f;
  float color_distance = 0.0f;  // Bhattacharyya over the colour blocks
  float score = 0.0f;           // combined; lower is better
};

struct Recognition {
  std::string label;        // an object name or kUnknownLabel
  std::string best_label;   // best object even when label is "unknown"
  float confidence = 0.0f;  // in [0, 1]
  std::string unknown_reason;  // why it was rejected, empty otherwise
  std::vector<Candidate> candidates;  // best first
};

// The in-memory model database: every training view with its descriptors,
// plus the VFH index over them.
//
// Ownership: stores copies of everything added (the VFH only once, inside
// the index).
// Thread-safety: all methods may be called concurrently. Classify holds a
// shared lock for its whole run, Add/Remove an exclusive one: a Classify sees
// the model set wholly before or wholly after a change, never torn.
// Unknown-rejection thresholds are derived from the stored views themselves
// (leave-one-out, or leave-fold-out, distances) and recomputed lazily after
// a change.
//
// Scoring (details in classifier.cc): score = d_vfh/s_vfh + w_geo d_geo/s_geo
// + w_col d_col/s_col over the stages enabled. Each scale s is the median,
// over the stored views, of that stage's distance between a view and its
// VFH-nearest *visible* view of the same object. Visible: every other view,
// except that an object of >= 10 views uploaded as a sequence (consecutive
// views much nearer each other than to views half the set apart, in VFH and
// colour: internal::LooksLikeSequence) is split into two viewpoint folds
// (two-means of its VFH, view_folds.h) and a view does not see its own
// fold. Consecutive frames of a sequence are near copies; calibrating a view
// against them says how far the next frame lies, not how far a new viewpoint
// does, and thresholds made so reject new viewpoints of known objects. Views
// taken at random poses keep leave-one-out, which already measures that.
// Each
// weight w in [0, 1] is 2 AUC - 1,
// AUC = how often the stage puts that same-object view closer than the
// VFH-nearest view of another object (so a stage that cannot separate the
// stored objects, e.g. colour of grey objects, is switched off by the data).
// Geometry sigmas include the object's spread: 1.4826 x the median absolute
// deviation of that dimension over its stored views (with the small-sample
// correction), so that a few views of something else filed under it (a
// mis-segmented or mislabelled cluster) do not widen its tolerance; such a
// view (> 3.5 sigma from the median of an object of >= 5 views) is a
// geometry outlier of its object. Above a known plane the footprint's
// sigmas (major, minor) also hold a fifth of the larger extent: one view
// sees a footprint only as far as it is visible, and that share changes
// with the camera's elevation (a ball's visible footprint is r (1 + sin e)
// deep), while the height above the plane does not.
// Thresholds, per (metric, stages, k), cached until the next change: every
// stored view (at most 1000, drawn with a fixed seed) is classified against
// the views visible to it; over those runs we take the 99th percentile (linear
// interpolation) of (a) the smallest VFH distance, (b) the best candidate's
// geometry distance, (c) its colour distance, (d) its score, each times 1.5;
// (b) and (d) leave out the geometry outliers.
// Floors: geometry 3 sigma. A query is "unknown" when, in this order, (a),
// (b), (c) or (d) is exceeded; unknown_reason names the test and both
// numbers. With fewer than two stored views nothing is rejected.
class ModelSet {
 public:
  struct View {
    int64_t id = 0;
    std::string object;
    ViewDescriptor descriptor;
  };

  ModelSet();
  ~ModelSet();
  ModelSet(const ModelSet&) = delete;
  ModelSet& operator=(const ModelSet&) = delete;

  // kInvalidArgument: a descriptor ValidateDescriptor (descriptor.h)
  // refuses, or an empty or reserved object name.
  // kAlreadyExists: the id is taken.
  Status Add(View view);
  // kNotFound when absent.
  Status RemoveView(int64_t id);
  // Returns the number of views removed (0 when the object is unknown).
  std::size_t RemoveObject(const std::string& object);

  // kFailedPrecondition when the set is empty; kInvalidArgument for a bad
  // query descriptor or options (k < 1).
  StatusOr<Recognition> Classify(const ViewDescriptor& query,
                                 const ClassifyOptions& options) const;

  // Computes (and caches) the calibration Classify would compute lazily for
  // these options, building the index's search structures on the way, so
  // that the first Classify after a load answers at full speed. Same
  // locking as Classify. kInvalidArgument when options.k < 1; OK on an
  // empty set (nothing to do).
  Status Prepare(const ClassifyOptions& options) const;

  // True when Prepare(options) has nothing left to do: the calibration is
  // cached and the index's lists are built (or not needed).
  bool IsPrepared(const ClassifyOptions& options) const;

  // What Prepare computed for the current views - the index's lists and
  // every cached calibration - as bytes, so that a restart can take them
  // back with LoadPrepared instead of recomputing them (~3 s of a 100k-view
  // cold start). Nothing prepared gives a valid snapshot that holds nothing.
  // The bytes fit only these views: the caller stores them keyed by what
  // identifies the views (mugshotd: the database's change sequence, view
  // count and descriptor settings). Same locking as Classify.
  std::string SavePrepared() const;
  // Takes back a SavePrepared snapshot of the same views; Classify then
  // gives exactly the results it gave in the set that saved it.
  // kDataLoss: not a snapshot (truncated, corrupt, another byte order).
  // kFailedPrecondition: written by a build whose calibration or list code
  // differs from this one's. kInvalidArgument: it does not fit these views
  // (other ids or counts). On any error nothing changes (Prepare then
  // recomputes). Same locking as Add.
  Status LoadPrepared(std::string_view bytes);

  // A hint before a bulk load of about `views` views: storage is sized once
  // instead of doubling while it fills.
  void Reserve(std::size_t views);

  std::size_t size() const;
  std::vector<std::string> Objects() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace mugshot
