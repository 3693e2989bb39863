// The meta-classifier: VFH kNN -> geometry -> colour, with every stage's
// distance normalised by a scale measured on the model set itself. Here:
// ModelSet's public methods and the scoring (internal::Score); the stages'
// distances are in geometry_spread.cc and color_table.cc, the calibration
// in calibrate.cc, the snapshot format in prepared_snapshot.cc.
//
// Scoring of a candidate view c for a query q (lower is better):
//   score = d_vfh / s_vfh                      (all stage settings)
//         + w_geo * d_geo / s_geo              (vfh+geometry and up)
//         + w_col * d_col / s_col              (vfh+geometry+color)
// The candidates are the VFH-nearest views (k of them with VFH alone,
// kShortlistFactor * k with the later stages), of which the best-scoring k
// are kept.
// d_vfh: the VFH distance by the options' metric.
// d_geo: sqrt(sum_i w_i (diff_i / sigma_i)^2 / sum_i w_i) over height, major,
//   minor with w = 2, 1, 1 (height is the steadiest dimension: it does not
//   change with yaw or self-occlusion). sigma_i^2 = noise(z_q)^2 +
//   noise(z_c)^2 + spread_i(object of c)^2, noise(z) = 1.2 mm + 1.9 mm/m^2 *
//   (max(z, 0.4 m) - 0.4 m)^2 (Kinect-class depth noise at range z),
//   spread_i = robust spread (1.4826 x median absolute deviation, see
//   RobustSpreadMm) of dimension i over that object's stored views; above a
//   known plane major and minor add (0.2 x the larger extent)^2 (see
//   kFootprintVisibilityShare). 0 when only one side's height is measured
//   above a plane (see FillGeometry).
// d_col: the minimum, over the stored views of c's object, of the mean over
//   the three colour blocks of -ln(BC) (BC = Bhattacharyya coefficient),
//   each capped at -ln(1e-3) (ObjectColor, ColorDistance). When it cannot
//   be measured the colour term is w_col (what a typical same-object match
//   costs) if the query has colour, 0 if it has none (see Score).
// s_*: median, over the stored views v, of the stage distance between v and
//   the same-object view nearest to v in VFH among the views visible to v
//   (what a new view of a known object typically scores), floored (see
//   Calibrate).
// w_*: 2 AUC - 1 in [0, 1], AUC = how often the stage puts that same-object
//   view closer than the VFH-nearest view of another object (see
//   Calibrate).
// The label is the object of the best-scoring candidate (= the object whose
// best candidate scores lowest).
#include "mugshot/core/classifier.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <tuple>
#include <unordered_map>
#include <utility>
#include <vector>

#include "calibrate.h"
#include "classifier_internal.h"
#include "color_table.h"
#include "geometry_spread.h"
#include "mugshot/core/index.h"
#include "prepared_snapshot.h"
#include "sync.h"

namespace mugshot {
namespace {

// Size of the VFH shortlist re-ranked by geometry and colour, in units of k.
constexpr std::size_t kShortlistFactor = 5;

// A table derived from the stored views (ColorTable, SpreadTable,
// FoldTable), built at most once per model generation and then shared
// read-only by every reader of that generation through the returned
// pointer, which stays valid after a change. Not thread-safe itself:
// ModelSet::Impl guards it with cache_mu.
template <typename T>
class PerGeneration {
 public:
  template <typename Build>
  std::shared_ptr<const T> Get(uint64_t generation, Build&& build) {
    if (!table_ || generation_ != generation) {
      table_ = std::make_shared<const T>(build());
      generation_ = generation;
    }
    return table_;
  }
  void Reset() { table_.reset(); }

 private:
  std::shared_ptr<const T> table_;
  uint64_t generation_ = 0;
};

}  // namespace

const char* StagesName(Stages s) {
  switch (s) {
    case Stages::kVfh:
      return "vfh";
    case Stages::kVfhGeometry:
      return "vfh+geometry";
    case Stages::kVfhGeometryColor:
      return "vfh+geometry+color";
  }
  return "vfh+geometry+color";
}

std::optional<Stages> ParseStages(std::string_view name) {
  std::string lower(name);
  std::transform(lower.begin(), lower.end(), lower.begin(),
                 [](unsigned char c) { return std::tolower(c); });
  if (lower == "vfh") {
    return Stages::kVfh;
  } else if (lower == "vfh+geometry" || lower == "vfh+geo") {
    return Stages::kVfhGeometry;
  } else if (lower == "vfh+geometry+color" || lower == "vfh+geometry+colour" ||
             lower == "vfh+geo+color" || lower == "all") {
    return Stages::kVfhGeometryColor;
  }
  return std::nullopt;
}

namespace internal {

std::size_t ShortlistSize(const ClassifyOptions& opt) {
  const std::size_t k = static_cast<std::size_t>(opt.k);
  return opt.stages == Stages::kVfh ? k : k * kShortlistFactor;
}

StatusOr<std::vector<Candidate>> Score(
    const ModelStore& store, const ViewDescriptor& q,
    const ClassifyOptions& opt, const Calibration& cal,
    const VfhIndex::Filter* visible, const SpreadTable* spreads,
    const ColorTable* colors, const std::vector<Neighbor>* known) {
  const auto& views = store.views;
  const VfhIndex& index = store.index;
  const std::size_t k = static_cast<std::size_t>(opt.k);
  const std::size_t pool = ShortlistSize(opt);
  // `known`: the caller's kNN of q (Calibrate's). The exact path orders
  // by (distance, id) whatever k is asked, so its first `pool` visible
  // views are the ones a filtered search of `pool` returns; when it holds
  // fewer (the calibration hides q's neighbours), that search is made.
  StatusOr<std::vector<Neighbor>> searched = std::vector<Neighbor>();
  if (known != nullptr && visible != nullptr && known->size() < views.size()) {
    std::size_t shown = 0;
    for (const Neighbor& n : *known) shown += (*visible)(n.id) ? 1 : 0;
    if (shown < pool) known = nullptr;
  }
  if (known == nullptr) {
    searched = visible ? index.Search(q.vfh, pool, opt.metric, *visible)
                       : index.Search(q.vfh, pool, opt.metric);
    if (!searched.ok()) return searched.status();
    known = &*searched;
  }
  std::vector<Candidate> out;
  out.reserve(known->size());
  std::unordered_map<std::string, std::optional<float>> color_memo;
  for (const Neighbor& n : *known) {
    if (visible && !(*visible)(n.id)) continue;
    if (out.size() == pool) break;
    const ModelSet::View& m = views.at(n.id);
    Candidate c;
    c.view_id = n.id;
    c.label = m.object;
    c.vfh_distance = n.distance;
    double score = n.distance / cal.s_vfh;
    if (UsesGeometry(opt.stages)) {
      FillGeometry(q, m, *spreads, &c);
      score += cal.w_geo * c.geometry_distance / cal.s_geo;
    }
    if (UsesColor(opt.stages)) {
      // Colour is a property of the object more than of one view (a cow
      // mug's patches come and go with yaw): compare with the object's
      // closest-coloured view, computed once per object per query.
      auto memo = color_memo.find(m.object);
      if (memo == color_memo.end()) {
        memo = color_memo
                   .emplace(m.object,
                            ObjectColor(store, q, m.object, visible, colors))
                   .first;
      }
      auto cd = memo->second;
      if (cd) {
        c.color_distance = *cd;
        score += cal.w_col * *cd / cal.s_col;
      } else if (!q.color.empty()) {
        // The query has colour, the model has none: neither evidence for
        // nor against; charge what a typical same-object match costs.
        score += cal.w_col;
      }
    }
    c.score = static_cast<float>(score);
    out.push_back(std::move(c));
  }
  std::stable_sort(
      out.begin(), out.end(),
      [](const Candidate& a, const Candidate& b) { return a.score < b.score; });
  if (out.size() > k) out.resize(k);
  return out;
}

}  // namespace internal

// ModelSet's state: the stored views (internal::ModelStore, guarded by mu)
// and what is derived from them once per generation (the calibrations and
// tables, guarded by cache_mu).
struct ModelSet::Impl : internal::ModelStore {
  // Guards the ModelStore: Add, Remove and LoadPrepared hold it
  // exclusively, every reader shared; writers go first (sync.h).
  mutable internal::WriterPriorityMutex mu;

  // Calibration cache, keyed by (metric, stages, k). Guarded by cache_mu,
  // which is only ever taken while holding mu (shared or exclusive), so the
  // lock order is always mu -> cache_mu.
  mutable internal::Mutex cache_mu;
  mutable std::map<std::tuple<int, int, int>, internal::Calibration> cache
      GUARDED_BY(cache_mu);
  // The colour table (guarded by cache_mu), shared by calibration and every
  // Classify until the next change: without it each Classify's ObjectColor
  // would scan every view of each candidate object.
  mutable PerGeneration<internal::ColorTable> color_table GUARDED_BY(cache_mu);
  // The robust geometry spreads (guarded by cache_mu).
  mutable PerGeneration<internal::SpreadTable> spread_table
      GUARDED_BY(cache_mu);
  // The views' viewpoint folds (guarded by cache_mu).
  mutable PerGeneration<internal::FoldTable> fold_table GUARDED_BY(cache_mu);

  std::shared_ptr<const internal::FoldTable> FoldTableLocked() const
      REQUIRES(cache_mu) {
    return fold_table.Get(generation,
                          [this] { return internal::BuildFoldTable(*this); });
  }

  std::shared_ptr<const internal::ColorTable> ColorTableLocked() const
      REQUIRES(cache_mu) {
    return color_table.Get(generation,
                           [this] { return internal::BuildColorTable(*this); });
  }

  std::shared_ptr<const internal::ColorTable> GetColorTable() const {
    internal::MutexLock lock(&cache_mu);
    return ColorTableLocked();
  }

  std::shared_ptr<const internal::SpreadTable> SpreadTableLocked() const
      REQUIRES(cache_mu) {
    return spread_table.Get(
        generation, [this] { return internal::BuildSpreadTable(*this); });
  }

  std::shared_ptr<const internal::SpreadTable> GetSpreadTable() const {
    internal::MutexLock lock(&cache_mu);
    return SpreadTableLocked();
  }

  internal::Calibration GetCalibration(const ClassifyOptions& opt) const {
    internal::MutexLock lock(&cache_mu);
    const auto key = std::make_tuple(static_cast<int>(opt.metric),
                                     static_cast<int>(opt.stages), opt.k);
    auto it = cache.find(key);
    if (it != cache.end() && it->second.generation == generation) {
      return it->second;
    }
    // Computed under cache_mu: concurrent classifiers wait for one
    // calibration instead of each running the O(N^2) pass.
    const std::shared_ptr<const internal::FoldTable> folds = FoldTableLocked();
    const std::shared_ptr<const internal::ColorTable> colors =
        ColorTableLocked();
    const std::shared_ptr<const internal::SpreadTable> spreads =
        SpreadTableLocked();
    internal::Calibration cal =
        internal::Calibrate(*this, opt, *folds, *colors, *spreads);
    cache[key] = cal;
    return cal;
  }

  void Changed() {
    ++generation;
    internal::MutexLock lock(&cache_mu);
    cache.clear();
    color_table.Reset();
    spread_table.Reset();
    fold_table.Reset();
  }
};

ModelSet::ModelSet() : impl_(std::make_unique<Impl>()) {}
ModelSet::~ModelSet() = default;

Status ModelSet::Add(View view) {
  if (view.object.empty()) return InvalidArgumentError("empty object name");
  if (view.object == kUnknownLabel) {
    return InvalidArgumentError("\"unknown\" is reserved and cannot name an object");
  }
  MUGSHOT_RETURN_IF_ERROR(ValidateDescriptor(view.descriptor, "view"));
  internal::WriterLock lock(&impl_->mu);
  Impl& im = *impl_;
  if (im.views.count(view.id) != 0) {
    return AlreadyExistsError("view " + std::to_string(view.id) +
                              " already exists");
  }
  MUGSHOT_RETURN_IF_ERROR(im.index.Add(view.id, view.descriptor.vfh));
  const std::string object = view.object;
  const int64_t id = view.id;
  // The index keeps the VFH (1.2 KB per view); a second copy here would be
  // a quarter of the server's memory per view.
  std::vector<float>().swap(view.descriptor.vfh);
  im.views.emplace(id, std::move(view));
  auto& ids = im.by_object[object];
  // Ids usually arrive ascending (the database loads them in id order):
  // append instead of an O(n) insert.
  if (ids.empty() || ids.back() < id) {
    ids.push_back(id);
  } else {
    ids.insert(std::lower_bound(ids.begin(), ids.end(), id), id);
  }
  im.Changed();
  return OkStatus();
}

Status ModelSet::RemoveView(int64_t id) {
  internal::WriterLock lock(&impl_->mu);
  Impl& im = *impl_;
  auto it = im.views.find(id);
  if (it == im.views.end()) {
    return NotFoundError("view " + std::to_string(id) + " not found");
  }
  MUGSHOT_RETURN_IF_ERROR(im.index.Remove(id));
  const std::string object = it->second.object;
  im.views.erase(it);
  auto& ids = im.by_object[object];
  ids.erase(std::remove(ids.begin(), ids.end(), id), ids.end());
  if (ids.empty()) im.by_object.erase(object);
  im.Changed();
  return OkStatus();
}

std::size_t ModelSet::RemoveObject(const std::string& object) {
  internal::WriterLock lock(&impl_->mu);
  Impl& im = *impl_;
  auto it = im.by_object.find(object);
  if (it == im.by_object.end()) return 0;
  const std::vector<int64_t> ids = it->second;
  for (int64_t id : ids) {
    // Cannot fail: every id in by_object is in the index.
    (void)im.index.Remove(id);
    im.views.erase(id);
  }
  im.by_object.erase(object);
  im.Changed();
  return ids.size();
}

Status ModelSet::Prepare(const ClassifyOptions& options) const {
  if (options.k < 1) return InvalidArgumentError("k must be at least 1");
  internal::ReaderLock lock(&impl_->mu);
  if (impl_->views.empty()) return OkStatus();
  MUGSHOT_RETURN_IF_ERROR(impl_->index.Prepare());
  (void)impl_->GetCalibration(options);
  // Calibration builds the tables too, unless the calibration came from a
  // snapshot (LoadPrepared): then the first Classify would build them.
  if (internal::UsesColor(options.stages)) (void)impl_->GetColorTable();
  if (internal::UsesGeometry(options.stages)) (void)impl_->GetSpreadTable();
  return OkStatus();
}

void ModelSet::Reserve(std::size_t views) {
  internal::WriterLock lock(&impl_->mu);
  impl_->index.Reserve(views);
  impl_->views.reserve(views);
}

bool ModelSet::IsPrepared(const ClassifyOptions& options) const {
  internal::ReaderLock lock(&impl_->mu);
  internal::MutexLock cl(&impl_->cache_mu);
  auto it = impl_->cache.find(std::make_tuple(static_cast<int>(options.metric),
                                              static_cast<int>(options.stages),
                                              options.k));
  return it != impl_->cache.end() &&
         it->second.generation == impl_->generation &&
         !impl_->index.NeedsLists();
}

std::string ModelSet::SavePrepared() const {
  internal::ReaderLock lock(&impl_->mu);
  const Impl& im = *impl_;
  internal::PreparedSnapshot snapshot;
  snapshot.views = static_cast<uint64_t>(im.views.size());
  snapshot.lists = im.index.ExportLists();
  {
    internal::MutexLock cl(&im.cache_mu);
    for (const auto& [key, cal] : im.cache) {
      if (cal.generation != im.generation) continue;
      snapshot.calibrations.push_back(
          {std::get<0>(key), std::get<1>(key), std::get<2>(key), cal});
    }
  }
  return internal::EncodePrepared(snapshot, im.index.dim());
}

Status ModelSet::LoadPrepared(std::string_view bytes) {
  StatusOr<internal::PreparedSnapshot> snapshot =
      internal::DecodePrepared(bytes);
  if (!snapshot.ok()) return snapshot.status();
  const uint64_t views = snapshot->views;
  const std::optional<VfhIndex::Lists>& lists = snapshot->lists;
  std::vector<internal::PreparedCalibration>& cals = snapshot->calibrations;

  internal::WriterLock lock(&impl_->mu);
  Impl& im = *impl_;
  if (views != im.views.size()) {
    return InvalidArgumentError("prepared-models snapshot of " +
                                std::to_string(views) + " views, not " +
                                std::to_string(im.views.size()));
  }
  // The lists last checked (ImportLists validates before it changes
  // anything), so a refused snapshot leaves the calibrations alone too.
  if (lists) MUGSHOT_RETURN_IF_ERROR(im.index.ImportLists(*lists));
  internal::MutexLock cl(&im.cache_mu);
  for (internal::PreparedCalibration& p : cals) {
    p.cal.generation = im.generation;
    im.cache[std::make_tuple(p.metric, p.stages, p.k)] = p.cal;
  }
  return OkStatus();
}

std::size_t ModelSet::size() const {
  internal::ReaderLock lock(&impl_->mu);
  return impl_->views.size();
}

std::vector<std::string> ModelSet::Objects() const {
  internal::ReaderLock lock(&impl_->mu);
  std::vector<std::string> out;
  for (const auto& [name, ids] : impl_->by_object) out.push_back(name);
  return out;
}

namespace {

std::string Fmt(const char* fmt, double a, double b) {
  char buf[160];
  std::snprintf(buf, sizeof(buf), fmt, a, b);
  return buf;
}

}  // namespace

StatusOr<Recognition> ModelSet::Classify(const ViewDescriptor& query,
                                         const ClassifyOptions& options) const {
  if (options.k < 1) return InvalidArgumentError("k must be at least 1");
  if (!(options.min_confidence >= 0.0f && options.min_confidence <= 1.0f)) {
    return InvalidArgumentError("min_confidence must be in [0, 1]");
  }
  MUGSHOT_RETURN_IF_ERROR(ValidateDescriptor(query, "query"));
  internal::ReaderLock lock(&impl_->mu);
  const Impl& im = *impl_;
  if (im.views.empty()) {
    return FailedPreconditionError("the model set is empty");
  }
  const internal::Calibration cal = im.GetCalibration(options);
  const std::shared_ptr<const internal::ColorTable> colors =
      internal::UsesColor(options.stages) ? im.GetColorTable() : nullptr;
  const std::shared_ptr<const internal::SpreadTable> spreads =
      internal::UsesGeometry(options.stages) ? im.GetSpreadTable() : nullptr;
  auto scored = internal::Score(im, query, options, cal, nullptr, spreads.get(),
                                colors.get());
  if (!scored.ok()) return scored.status();
  Recognition r;
  r.candidates = std::move(scored).value();
  if (r.candidates.empty()) return InternalError("VFH search found no views");
  const Candidate& best = r.candidates.front();
  r.best_label = best.label;
  r.label = best.label;

  // Confidence: softmax of -score over each object's best candidate. With a
  // single object among the candidates the worst candidate's score stands in
  // for the rest of the database (its views score at least that much).
  std::map<std::string, float> object_best;
  for (const Candidate& c : r.candidates) {
    auto it = object_best.find(c.label);
    if (it == object_best.end() || c.score < it->second) object_best[c.label] = c.score;
  }
  double z = 0.0;
  for (const auto& [name, s] : object_best) z += std::exp(-(s - best.score));
  if (object_best.size() == 1) {
    z += std::exp(-(r.candidates.back().score - best.score));
  }
  r.confidence = static_cast<float>(1.0 / z);

  if (!options.allow_unknown) return r;

  float min_vfh = std::numeric_limits<float>::infinity();
  for (const Candidate& c : r.candidates) min_vfh = std::min(min_vfh, c.vfh_distance);
  auto reject = [&](std::string reason, double value, double threshold) {
    r.label = kUnknownLabel;
    r.unknown_reason = std::move(reason);
    // How far beyond the threshold the evidence lies, in [0, 1).
    r.confidence = std::isfinite(value) && value > 0.0
                       ? static_cast<float>(1.0 - threshold / value)
                       : 1.0f;
    r.confidence = std::clamp(r.confidence, 0.0f, 1.0f);
  };
  if (!(min_vfh <= cal.t_vfh)) {
    reject(Fmt("vfh distance %.4g > threshold %.4g", min_vfh, cal.t_vfh),
           min_vfh, cal.t_vfh);
    return r;
  }
  if (internal::UsesGeometry(options.stages) &&
      best.geometry_distance > cal.t_geo) {
    // Is it the height that rules every candidate out?
    float min_dh = std::numeric_limits<float>::infinity();
    bool height_everywhere = true;
    for (const Candidate& c : r.candidates) {
      const float sigma =
          internal::HeightSigmaMm(query, im.views.at(c.view_id), *spreads);
      min_dh = std::min(min_dh, std::fabs(c.height_diff_mm));
      if (std::fabs(c.height_diff_mm) <=
          internal::kMinGeometryThreshold * sigma) {
        height_everywhere = false;
      }
    }
    if (height_everywhere) {
      reject(Fmt("height differs by %.1f mm from every candidate "
                 "(geometry distance %.3g sigma)",
                 min_dh, best.geometry_distance),
             best.geometry_distance, cal.t_geo);
    } else {
      reject(Fmt("geometry distance %.3g > threshold %.3g",
                 best.geometry_distance, cal.t_geo),
             best.geometry_distance, cal.t_geo);
    }
    return r;
  }
  if (internal::UsesColor(options.stages) &&
      internal::ColorDistance(query, im.views.at(best.view_id).descriptor) &&
      best.color_distance > cal.t_col) {
    reject(Fmt("color distance %.3g > threshold %.3g", best.color_distance,
               cal.t_col),
           best.color_distance, cal.t_col);
    return r;
  }
  if (best.score > cal.t_score) {
    reject(Fmt("score %.3g > threshold %.3g", best.score, cal.t_score),
           best.score, cal.t_score);
    return r;
  }
  if (r.confidence < options.min_confidence) {
    const float confidence = r.confidence;
    reject(Fmt("confidence %.3g < minimum %.3g", confidence,
               options.min_confidence),
           options.min_confidence, confidence);
  }
  return r;
}

}  // namespace mugshot
