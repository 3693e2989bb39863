// Calibrate (see calibrate.h), in passes: the sample of views and what each
// may be matched with (SampleViews), the scale pass (ScalePass: every
// sampled view against its VFH-nearest same-object view and its VFH-nearest
// rival), the scales and weights from those figures (SetScales), and the
// threshold pass (ThresholdPass: every sampled view classified against the
// views visible to it) with the thresholds from its figures.
#include "calibrate.h"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <numeric>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "parallel.h"
#include "view_folds.h"

namespace mugshot {
namespace internal {
namespace {

using View = ModelSet::View;

// Views used by the leave-one-out calibration at most (chosen with a fixed
// seed when there are more): keeps it at ~1e3 searches.
constexpr std::size_t kMaxCalibrationViews = 1000;
// Sampled views per calibration thread at least: smaller sets are not worth
// a thread.
constexpr std::size_t kCalibrationChunk = 128;
constexpr double kThresholdQuantile = 0.99;
constexpr double kThresholdMargin = 1.5;
// Below one sigma geometry differences are noise; normalising by a smaller
// scale would let sensor noise outvote VFH.
constexpr double kMinGeometryScale = 1.0;
constexpr double kMinColorScale = 0.02;
constexpr double kMinVfhScale = 1e-6;

double Median(std::vector<double> v) {
  if (v.empty()) return std::numeric_limits<double>::quiet_NaN();
  const std::size_t mid = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + mid, v.end());
  return v[mid];
}

double Quantile(std::vector<double> v, double q) {
  if (v.empty()) return std::numeric_limits<double>::quiet_NaN();
  std::sort(v.begin(), v.end());
  const double pos = q * static_cast<double>(v.size() - 1);
  const std::size_t lo = static_cast<std::size_t>(std::floor(pos));
  const std::size_t hi = std::min(lo + 1, v.size() - 1);
  return v[lo] + (pos - lo) * (v[hi] - v[lo]);
}

// 1 when the stage ranks the same-object view closer than the rival.
double Vote(double same, double rival) {
  return same < rival ? 1.0 : same == rival ? 0.5 : 0.0;
}

// 2 AUC - 1: 0 for a stage no better than chance, 1 for a perfect one.
// Without any evidence (a single object) the stage keeps full weight.
double Weight(const std::vector<double>& votes) {
  if (votes.empty()) return 1.0;
  const double auc =
      std::accumulate(votes.begin(), votes.end(), 0.0) / votes.size();
  return std::clamp(2.0 * auc - 1.0, 0.0, 1.0);
}

// The views a calibration measures and, for each stored view, its object and
// fold as one code. Built by SampleViews; read-only (and so safe to share
// between the passes' threads) afterwards; holds copies, no reference to
// the store or the FoldTable.
struct CalibrationSample {
  // The sampled views' ids, ascending.
  std::vector<int64_t> ids;
  // Per stored view, 4 x object + (fold + 1), fold + 1 = 0 for an object
  // without folds: one look-up answers "same object?" and "same fold?".
  // The filtered searches call their filter for every row they probe
  // (millions at 100k views), so the look-up is a flat array by id - lo_id
  // when the ids are dense (SQLite rowids), a map when they are not.
  int64_t lo_id = 0;
  bool dense_ids = false;
  std::vector<int32_t> object_dense;
  std::unordered_map<int64_t, int32_t> object_sparse;
  // The sampled views' descriptors with their VFH, which the stored views
  // keep only in the index (see ModelSet::Add).
  std::unordered_map<int64_t, ViewDescriptor> sampled;

  // The code of view id; -1 when it is not stored.
  int32_t CodeOf(int64_t id) const {
    if (dense_ids) {
      const uint64_t k = static_cast<uint64_t>(id - lo_id);
      return k < object_dense.size() ? object_dense[k] : -1;
    }
    auto it = object_sparse.find(id);
    return it == object_sparse.end() ? -1 : it->second;
  }
  // The object of view id as a small integer; -1 when it is not stored.
  int32_t ObjectOf(int64_t id) const {
    const int32_t code = CodeOf(id);
    return code < 0 ? -1 : code / 4;
  }
  // What a calibration query `id` may be matched with: every other view
  // but, when its object has folds, those of its own fold. Consecutive
  // frames of a sequence are near copies of each other; calibrating on
  // them says how far the next frame lies, not how far a new viewpoint
  // of the object does, and thresholds measured so are too tight for the
  // latter (wrgbd look-alikes trained at one elevation come out "unknown"
  // from another). The filter refers to this sample.
  VfhIndex::Filter VisibleFor(int64_t id) const {
    const int32_t own = CodeOf(id);
    const bool folded = own >= 0 && own % 4 != 0;
    return [this, id, own, folded](int64_t other) {
      return other != id && !(folded && CodeOf(other) == own);
    };
  }
};

// The sample of store's views (every view up to kMaxCalibrationViews, else
// that many drawn with a fixed seed) with their VFH, and the codes of every
// stored view by the objects of store and their folds.
CalibrationSample SampleViews(const ModelStore& store, const FoldTable& folds) {
  const auto& views = store.views;
  const auto& by_object = store.by_object;
  CalibrationSample s;
  std::vector<int64_t>& ids = s.ids;
  ids.reserve(views.size());
  for (const auto& [id, v] : views) ids.push_back(id);
  std::sort(ids.begin(), ids.end());
  s.lo_id = ids.empty() ? 0 : ids.front();
  s.dense_ids =
      !ids.empty() && static_cast<uint64_t>(ids.back() - s.lo_id) <
                          4 * static_cast<uint64_t>(ids.size()) + 1024;
  if (s.dense_ids) {
    s.object_dense.assign(static_cast<std::size_t>(ids.back() - s.lo_id) + 1,
                          -1);
  } else {
    s.object_sparse.reserve(ids.size());
  }
  {
    int32_t next = 0;
    for (const auto& [object, members] : by_object) {
      for (int64_t id : members) {
        auto f = folds.fold.find(id);
        const int32_t code =
            4 * next + (f == folds.fold.end() ? 0 : 1 + f->second);
        if (s.dense_ids) {
          s.object_dense[static_cast<std::size_t>(id - s.lo_id)] = code;
        } else {
          s.object_sparse.emplace(id, code);
        }
      }
      ++next;
    }
  }
  if (ids.size() > kMaxCalibrationViews) {
    std::mt19937 rng(0x6d756773);  // fixed: calibration is reproducible
    std::shuffle(ids.begin(), ids.end(), rng);
    ids.resize(kMaxCalibrationViews);
    std::sort(ids.begin(), ids.end());
  }
  // The sampled ones get their VFH back once, for both passes.
  s.sampled.reserve(ids.size());
  for (int64_t id : ids) {
    ViewDescriptor d = views.at(id).descriptor;
    auto vfh = store.index.Descriptor(id);
    if (vfh.ok()) d.vfh = std::move(vfh).value();
    s.sampled.emplace(id, std::move(d));
  }
  return s;
}

// What the passes read: the store, the options calibrated, the sample and
// the store's tables. References only; valid while Calibrate runs.
struct CalibrationInputs {
  const ModelStore& store;          // the views calibrated on
  const ClassifyOptions& opt;       // metric, stages and k calibrated for
  const CalibrationSample& sample;  // SampleViews(store, its folds)
  const ColorTable& colors;         // store's colour table
  const SpreadTable& spreads;       // store's geometry spreads
};

// The scale pass's figures, in sample order: the stage distances between a
// sampled view and its VFH-nearest same-object view (dv, dg, dc), and the
// stages' votes between that view and the VFH-nearest view of another
// object (geo_votes, col_votes).
struct ScaleFigures {
  std::vector<double> dv, dg, dc, geo_votes, col_votes;
};

// The scale pass for sampled view ids[si]: appends its figures to acc, and
// keeps in *knn its kNN of first_k (empty when the search failed; a search
// that ran holds the view itself at least).
void MeasureScales(const CalibrationInputs& in, std::size_t first_k,
                   std::size_t si, ScaleFigures* acc_out,
                   std::vector<Neighbor>* knn) {
  const auto& views = in.store.views;
  const auto& by_object = in.store.by_object;
  const VfhIndex& index = in.store.index;
  const ClassifyOptions& opt = in.opt;
  ScaleFigures& acc = *acc_out;
  const int64_t id = in.sample.ids[si];
  const View& v = views.at(id);
  const ViewDescriptor& vd = in.sample.sampled.at(id);
  const auto& same = by_object.at(v.object);
  const View* best = nullptr;
  float best_d = std::numeric_limits<float>::infinity();
  const View* rival = nullptr;
  float rival_d = std::numeric_limits<float>::infinity();
  // Both the VFH-nearest same-object view and the VFH-nearest view of
  // another object come from the index's kNN when it holds them (the
  // filtered searches below otherwise): a scan of every view for each
  // sampled view would make the first Classify O(1000 N). Below
  // exact_search_max the kNN is exact with ties by ascending id, i.e. the
  // same views the filtered searches below pick.
  const bool want_same = same.size() >= 2;
  const bool want_rival = by_object.size() >= 2;
  // One kNN (of first_k, at least 32); what it misses comes from the
  // filtered searches below (growing k instead would re-rank up to
  // 4 x 2048 rows exactly per sampled view).
  const VfhIndex::Filter visible = in.sample.VisibleFor(id);
  auto nn = index.Search(vd.vfh, std::min(first_k, views.size()), opt.metric);
  if (nn.ok()) {
    for (const Neighbor& n : *nn) {
      if (!visible(n.id)) continue;
      const View& o = views.at(n.id);
      if (o.object == v.object) {
        if (!best) {
          best = &o;
          best_d = n.distance;
        }
      } else if (!rival) {
        rival = &o;
        rival_d = n.distance;
      }
      if ((best || !want_same) && (rival || !want_rival)) break;
    }
    *knn = std::move(nn).value();
  }
  // Only when the kNN missed: a search restricted to the wanted views
  // (exact below exact_search_max, with ties by ascending id; the clustered
  // path probes further until it holds such views instead of scanning all
  // N: with many views per object the rival lies beyond the 64 re-ranked
  // candidates for most sampled views).
  auto nearest_where = [&](const VfhIndex::Filter& accept,
                           float* dist) -> const View* {
    auto nn = index.Search(vd.vfh, 1, opt.metric, accept);
    if (!nn.ok() || nn->empty()) return nullptr;
    *dist = nn->front().distance;
    return &views.at(nn->front().id);
  };
  const CalibrationSample& sample = in.sample;
  const int32_t own = sample.ObjectOf(id);
  if (!best && want_same) {
    best = nearest_where(
        [&](int64_t other) {
          return sample.ObjectOf(other) == own && visible(other);
        },
        &best_d);
  }
  if (!best) return;
  if (std::isfinite(best_d)) acc.dv.push_back(best_d);
  Candidate c;
  FillGeometry(vd, *best, in.spreads, &c);
  acc.dg.push_back(c.geometry_distance);
  // Object-level colour distance, as Score uses it.
  auto object_color = [&](const std::string& object) {
    return ObjectColor(in.store, vd, object, &visible, &in.colors);
  };
  const auto cd = object_color(v.object);
  if (cd) acc.dc.push_back(*cd);
  // The VFH-nearest view of another object: the confuser the later
  // stages must beat.
  if (!rival && want_rival) {
    rival = nearest_where(
        [&](int64_t other) { return sample.ObjectOf(other) != own; }, &rival_d);
  }
  if (!rival) return;
  Candidate cr;
  FillGeometry(vd, *rival, in.spreads, &cr);
  acc.geo_votes.push_back(Vote(c.geometry_distance, cr.geometry_distance));
  if (cd) {
    if (auto cdr = object_color(rival->object)) {
      acc.col_votes.push_back(Vote(*cd, *cdr));
    }
  }
}

// The scale pass over every sampled view; *knn gets each one's kNN (see
// MeasureScales), indexed like sample.ids.
ScaleFigures ScalePass(const CalibrationInputs& in,
                       std::vector<std::vector<Neighbor>>* knn) {
  const std::vector<int64_t>& ids = in.sample.ids;
  // The sampled views are independent: chunks of them run on both cores
  // (internal::ParallelChunks; the index and the colour table are
  // read-only here), and their figures are concatenated in sample order,
  // so the scales are those of one thread.
  std::vector<ScaleFigures> scale_parts(
      internal::ChunkCount(ids.size(), kCalibrationChunk));
  // The threshold pass classifies every sampled view (Score) from a kNN of
  // its shortlist plus the view itself; this pass's kNN is made at least
  // that long and kept, so each sampled view is searched once for both.
  const std::size_t first_k =
      std::max<std::size_t>(32, ShortlistSize(in.opt) + 1);
  knn->assign(ids.size(), {});
  internal::ParallelChunks(
      ids.size(), kCalibrationChunk,
      [&](std::size_t chunk, std::size_t begin, std::size_t end) {
        for (std::size_t si = begin; si < end; ++si) {
          MeasureScales(in, first_k, si, &scale_parts[chunk], &(*knn)[si]);
        }
      });
  ScaleFigures all;
  for (const ScaleFigures& part : scale_parts) {
    all.dv.insert(all.dv.end(), part.dv.begin(), part.dv.end());
    all.dg.insert(all.dg.end(), part.dg.begin(), part.dg.end());
    all.dc.insert(all.dc.end(), part.dc.begin(), part.dc.end());
    all.geo_votes.insert(all.geo_votes.end(), part.geo_votes.begin(),
                         part.geo_votes.end());
    all.col_votes.insert(all.col_votes.end(), part.col_votes.begin(),
                         part.col_votes.end());
  }
  return all;
}

// The weights and scales of *cal from the scale pass's figures.
void SetScales(const CalibrationInputs& in, ScaleFigures figures,
               Calibration* cal) {
  std::vector<double>& dv = figures.dv;
  const std::vector<double>& dg = figures.dg;
  const std::vector<double>& dc = figures.dc;
  cal->w_geo = Weight(figures.geo_votes);
  cal->w_col = Weight(figures.col_votes);
  if (dv.empty()) {
    // No object has two views: fall back to the nearest view of any object.
    std::vector<double> d_any;
    for (int64_t id : in.sample.ids) {
      auto nn =
          in.store.index.Search(in.sample.sampled.at(id).vfh, 2, in.opt.metric);
      if (!nn.ok()) continue;
      for (const Neighbor& n : *nn) {
        if (n.id != id && std::isfinite(n.distance)) {
          d_any.push_back(n.distance);
          break;
        }
      }
    }
    dv = d_any;
  }
  if (!dv.empty()) cal->s_vfh = std::max(kMinVfhScale, Median(dv));
  cal->s_geo =
      dg.empty() ? kMinGeometryScale : std::max(kMinGeometryScale, Median(dg));
  cal->s_col = dc.empty() ? 1.0 : std::max(kMinColorScale, Median(dc));
}

// The threshold pass's figures over the runs, in sample order: the smallest
// VFH distance (lv), the best candidate's geometry (lg), colour (lc) and
// score (ls).
struct ThresholdFigures {
  std::vector<double> lv, lg, lc, ls;
};

// Classifies every sampled view against the views visible to it with the
// scales and weights of cal; knn: ScalePass's.
ThresholdFigures ThresholdPass(const CalibrationInputs& in,
                               const Calibration& cal,
                               const std::vector<std::vector<Neighbor>>& knn) {
  const auto& views = in.store.views;
  const ClassifyOptions& opt = in.opt;
  const std::vector<int64_t>& ids = in.sample.ids;
  std::vector<ThresholdFigures> threshold_parts(
      internal::ChunkCount(ids.size(), kCalibrationChunk));
  internal::ParallelChunks(
      ids.size(), kCalibrationChunk,
      [&](std::size_t chunk, std::size_t begin, std::size_t end) {
        ThresholdFigures& acc = threshold_parts[chunk];
        for (std::size_t si = begin; si < end; ++si) {
          const int64_t id = ids[si];
          const ViewDescriptor& vd = in.sample.sampled.at(id);
          const VfhIndex::Filter visible = in.sample.VisibleFor(id);
          auto cands = Score(in.store, vd, opt, cal, &visible, &in.spreads,
                             &in.colors, knn[si].empty() ? nullptr : &knn[si]);
          if (!cands.ok() || cands->empty()) continue;
          float min_vfh = std::numeric_limits<float>::infinity();
          for (const Candidate& c : *cands) {
            min_vfh = std::min(min_vfh, c.vfh_distance);
          }
          const Candidate& best = cands->front();
          if (std::isfinite(min_vfh)) acc.lv.push_back(min_vfh);
          // A view the robust spread calls an outlier of its object (a
          // cluster of something else, a merged or cut one) is many sigma
          // from every other view by design; letting the few such views
          // set the geometry and score thresholds would accept queries
          // just as far off. Their VFH and colour still count.
          const bool outlier = UsesGeometry(opt.stages) &&
                               IsGeometryOutlier(views.at(id), in.spreads);
          if (UsesGeometry(opt.stages) && !outlier)
            acc.lg.push_back(best.geometry_distance);
          if (UsesColor(opt.stages) &&
              ColorDistance(vd, views.at(best.view_id).descriptor)) {
            acc.lc.push_back(best.color_distance);
          }
          if (std::isfinite(best.score) && !outlier) {
            acc.ls.push_back(best.score);
          }
        }
      });
  ThresholdFigures all;
  for (const ThresholdFigures& part : threshold_parts) {
    all.lv.insert(all.lv.end(), part.lv.begin(), part.lv.end());
    all.lg.insert(all.lg.end(), part.lg.begin(), part.lg.end());
    all.lc.insert(all.lc.end(), part.lc.begin(), part.lc.end());
    all.ls.insert(all.ls.end(), part.ls.begin(), part.ls.end());
  }
  return all;
}

// The thresholds of *cal from the threshold pass's figures: the margin times
// the quantile of each, floored; infinite without figures.
void SetThresholds(const ThresholdFigures& f, Calibration* cal) {
  auto threshold = [](const std::vector<double>& v, double floor) {
    if (v.empty()) return std::numeric_limits<double>::infinity();
    return std::max(floor, kThresholdMargin * Quantile(v, kThresholdQuantile));
  };
  cal->t_vfh = threshold(f.lv, kMinVfhScale);
  cal->t_geo = threshold(f.lg, kMinGeometryThreshold);
  cal->t_col = threshold(f.lc, kMinColorScale);
  cal->t_score = threshold(f.ls, 0.0);
}

}  // namespace

FoldTable BuildFoldTable(const ModelStore& store) {
  const auto& views = store.views;
  const auto& by_object = store.by_object;
  const VfhIndex& index = store.index;
  FoldTable t;
  std::vector<float> rows, shown;
  for (const auto& [object, ids] : by_object) {
    if (ids.size() < internal::kMinViewsForFolds) continue;
    rows.clear();
    shown.clear();
    rows.reserve(ids.size() * kVfhBins);
    // The sequence test looks at everything a view shows (VFH and, when
    // every view has it, colour): a turntable of near-spheres changes
    // little in VFH from frame to frame or side to side, but its colour
    // follows the side in view.
    const std::size_t color = views.at(ids.front()).descriptor.color.size();
    bool complete = true;
    for (int64_t id : ids) {
      auto vfh = index.Descriptor(id);
      const std::vector<float>& c = views.at(id).descriptor.color;
      if (!vfh.ok() || c.size() != color) {
        complete = false;
        break;
      }
      rows.insert(rows.end(), vfh->begin(), vfh->end());
      shown.insert(shown.end(), vfh->begin(), vfh->end());
      shown.insert(shown.end(), c.begin(), c.end());
    }
    if (!complete || !internal::LooksLikeSequence(shown, kVfhBins + color)) {
      continue;
    }
    const std::vector<uint8_t> folds = internal::TwoFolds(rows, kVfhBins);
    for (std::size_t i = 0; i < folds.size(); ++i) {
      t.fold.emplace(ids[i], folds[i]);
    }
  }
  return t;
}

Calibration Calibrate(const ModelStore& store, const ClassifyOptions& opt,
                      const FoldTable& folds, const ColorTable& colors,
                      const SpreadTable& spreads) {
  Calibration cal;
  cal.generation = store.generation;
  const CalibrationSample sample = SampleViews(store, folds);
  const CalibrationInputs in{store, opt, sample, colors, spreads};
  // Scales: for every view, its VFH-nearest same-object view.
  std::vector<std::vector<Neighbor>> knn;
  SetScales(in, ScalePass(in, &knn), &cal);
  // Thresholds: classify every (sampled) view against all the others;
  // with nothing to compare with, no rejection.
  if (store.views.size() < 2) return cal;
  SetThresholds(ThresholdPass(in, cal, knn), &cal);
  return cal;
}

}  // namespace internal
}  // namespace mugshot
