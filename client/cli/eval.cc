#include "eval.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <limits>
#include <map>
#include <optional>
#include <regex>
#include <set>
#include <sstream>
#include <string>
#include <unordered_set>
#include <vector>

#include "baselines.h"
#include "input.h"
#include "mugshot/client/client.h"
#include "report.h"

namespace mugshot::cli {
namespace {

namespace fs = std::filesystem;
namespace mc = mugshot::client;
using json = nlohmann::json;

constexpr int kExitOk = 0;
constexpr int kExitServer = 1;
constexpr int kExitUsage = 2;
constexpr int kExitCheck = 3;

// Predictions that are not object names.
constexpr const char* kMissed = "(missed)";
constexpr const char* kUnknown = "unknown";

struct GroundTruth {
  std::string label;
  bool distractor = false;
  std::vector<int32_t> pixels;  // sorted; empty for labelled-tree files
};

struct Sample {
  std::string file;
  std::vector<GroundTruth> objects;
  bool single_object() const { return objects.size() == 1; }
};

std::vector<int32_t> DecodeRle(const json& rle) {
  std::vector<int32_t> out;
  for (size_t i = 0; i + 1 < rle.size(); i += 2) {
    const int32_t start = rle[i].get<int32_t>();
    const int32_t len = rle[i + 1].get<int32_t>();
    for (int32_t k = 0; k < len; ++k) out.push_back(start + k);
  }
  return out;
}

// The 308-bin descriptor PCL wrote beside a cluster (`x.pcd` ->
// `x_vfh.pcd`, one point with a `vfh` field, ASCII), or nullopt.
std::optional<std::vector<float>> ReadPclVfh(const std::string& cluster) {
  fs::path p(cluster);
  p.replace_filename(p.stem().string() + "_vfh.pcd");
  std::ifstream in(p);
  if (!in) return std::nullopt;
  std::string line;
  bool has_vfh = false;
  while (std::getline(in, line)) {
    if (line.rfind("FIELDS", 0) == 0) has_vfh = line.find("vfh") != line.npos;
    if (line.rfind("DATA", 0) == 0) {
      if (line.find("ascii") == line.npos) return std::nullopt;
      break;
    }
  }
  if (!has_vfh) return std::nullopt;
  std::vector<float> h;
  float v = 0;
  while (h.size() < 308 && in >> v) h.push_back(v);
  if (h.size() != 308) return std::nullopt;
  return h;
}

// Reads a dataset folder (see eval.h); errors go to `error`.
// views: a regular expression searched in each labelled-tree file name
// (nullptr = every file); synth folders ignore it.
std::optional<std::vector<Sample>> LoadDataset(const std::string& dir,
                                               const std::regex* views,
                                               std::string* error) {
  std::vector<Sample> samples;
  const fs::path root(dir);
  std::error_code ec;
  if (!fs::is_directory(root, ec)) {
    *error = dir + ": not a directory";
    return std::nullopt;
  }
  const fs::path manifest = root / "manifest.json";
  if (fs::exists(manifest)) {
    std::ifstream in(manifest);
    json m;
    try {
      in >> m;
      for (const json& f : m.at("frames")) {
        Sample s;
        s.file = (root / f.at("file").get<std::string>()).string();
        for (const json& o : f.at("objects")) {
          GroundTruth gt;
          gt.label = o.at("label").get<std::string>();
          gt.distractor = o.value("distractor", false);
          gt.pixels = DecodeRle(o.at("pixels_rle"));
          std::sort(gt.pixels.begin(), gt.pixels.end());
          s.objects.push_back(std::move(gt));
        }
        samples.push_back(std::move(s));
      }
    } catch (const std::exception& e) {
      *error = manifest.string() + ": bad manifest: " + e.what();
      return std::nullopt;
    }
    return samples;
  }
  std::vector<fs::path> objects;
  for (const auto& e : fs::directory_iterator(root, ec)) {
    if (e.is_directory()) objects.push_back(e.path());
  }
  std::sort(objects.begin(), objects.end());
  for (const fs::path& obj : objects) {
    std::vector<fs::path> files;
    for (const auto& e : fs::directory_iterator(obj, ec)) {
      const std::string name = e.path().filename().string();
      // vfh-kitchen keeps PCL's descriptors beside the clusters.
      if (name.size() > 8 && name.substr(name.size() - 8) == "_vfh.pcd") {
        continue;
      }
      if (!IsCloudFile(e.path().string())) continue;
      if (views && !std::regex_search(name, *views)) continue;
      files.push_back(e.path());
    }
    std::sort(files.begin(), files.end());
    for (const fs::path& f : files) {
      Sample s;
      s.file = f.string();
      s.objects.push_back({obj.filename().string(), false, {}});
      samples.push_back(std::move(s));
    }
  }
  if (samples.empty()) {
    *error = dir + ": no manifest.json and no <object>/<view> files (.pcd, "
                   ".ply, _crop.png)" +
             (views ? " matching the view filter" : "");
    return std::nullopt;
  }
  return samples;
}

struct Setting {
  std::string stages;
  std::string metric;
  std::string key() const { return stages + "/" + metric; }
};

// Per-setting tallies.
struct Tally {
  // confusion[truth][prediction] counts, truth = object label.
  std::map<std::string, std::map<std::string, int>> confusion;
  int known_total = 0, known_correct = 0;
  int unknown_total = 0, unknown_correct = 0;  // held-out objects
  int distractor_total = 0, distractor_rejected = 0;
  std::vector<double> latency_ms;         // client wall time per request
  std::vector<double> server_latency_ms;  // server total_ms
  std::vector<ReportError> errors;
  // (confidence, right) of every returned label, for the calibration error.
  std::vector<std::pair<double, bool>> confidences;

  void Add(const std::string& truth, const std::string& pred, bool holdout,
           bool distractor) {
    if (distractor) {
      ++distractor_total;
      if (pred == kUnknown || pred == kMissed) ++distractor_rejected;
      return;
    }
    ++confusion[truth][pred];
    if (holdout) {
      ++unknown_total;
      if (pred == kUnknown) ++unknown_correct;
    } else {
      ++known_total;
      if (pred == truth) ++known_correct;
    }
  }
  double accuracy() const {
    const int total = known_total + unknown_total;
    return total ? double(known_correct + unknown_correct) / total : 0.0;
  }
  double known_accuracy() const {
    return known_total ? double(known_correct) / known_total : 0.0;
  }
  double unknown_rate() const {
    return unknown_total ? double(unknown_correct) / unknown_total : 0.0;
  }
  // Mean of the per-class recognition rates (the paper's "mean").
  double mean_recognition(const std::set<std::string>& holdout) const {
    double sum = 0;
    int n = 0;
    for (const auto& [truth, row] : confusion) {
      int total = 0, ok = 0;
      const std::string want = holdout.count(truth) ? kUnknown : truth;
      for (const auto& [pred, c] : row) {
        total += c;
        if (pred == want) ok += c;
      }
      if (total) {
        sum += double(ok) / total;
        ++n;
      }
    }
    return n ? sum / n : 0.0;
  }
};

double Quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const double pos = q * (v.size() - 1);
  const size_t lo = static_cast<size_t>(std::floor(pos));
  const size_t hi = std::min(lo + 1, v.size() - 1);
  return v[lo] + (v[hi] - v[lo]) * (pos - lo);
}

// Matches each ground-truth object to the returned object covering most of
// its pixels; a match needs >= 50% of the truth's pixels, otherwise the
// object counts as missed. Labelled-tree samples (no pixels) take the
// largest returned object.
struct Prediction {
  std::string label;
  double overlap = 0;  // share of the truth's pixels the match covers
  double confidence = 0;  // the server's, of `label`
};

std::vector<Prediction> Predictions(const Sample& s,
                                    const mc::ClassifyResult& r) {
  std::vector<Prediction> out;
  for (const GroundTruth& gt : s.objects) {
    if (gt.pixels.empty()) {
      out.push_back(r.objects.empty()
                        ? Prediction{kMissed, 0, 0}
                        : Prediction{r.objects.front().label, 1,
                                     r.objects.front().confidence});
      continue;
    }
    size_t best_overlap = 0;
    const mc::ObjectResult* best = nullptr;
    for (const mc::ObjectResult& o : r.objects) {
      size_t overlap = 0;
      for (uint32_t idx : o.indices) {
        if (std::binary_search(gt.pixels.begin(), gt.pixels.end(),
                               static_cast<int32_t>(idx))) {
          ++overlap;
        }
      }
      if (overlap > best_overlap) {
        best_overlap = overlap;
        best = &o;
      }
    }
    const double share = double(best_overlap) / gt.pixels.size();
    if (best && 2 * best_overlap >= gt.pixels.size()) {
      out.push_back({best->label, share, best->confidence});
    } else {
      out.push_back({kMissed, share, 0});
    }
  }
  return out;
}

std::vector<std::string> Expand(const std::vector<std::string>& items,
                                const std::vector<std::string>& all) {
  std::vector<std::string> out;
  for (const std::string& it : items) {
    std::stringstream ss(it);
    std::string tok;
    while (std::getline(ss, tok, ',')) {
      if (tok == "all") {
        out.insert(out.end(), all.begin(), all.end());
      } else if (!tok.empty()) {
        out.push_back(tok);
      }
    }
  }
  std::vector<std::string> uniq;
  for (const std::string& s : out) {
    if (std::find(uniq.begin(), uniq.end(), s) == uniq.end()) {
      uniq.push_back(s);
    }
  }
  return uniq;
}

struct CheckResult {
  std::string check;
  bool passed = false;
  std::string detail;
};

// One --check bar, parsed before anything is evaluated.
//   "order", "baseline": kOrder, kBaseline;
//   "[mean:]STAGES>=X": accuracy (or mean recognition) of a stage setting;
//   "unknown>=X", "known>=X": the full cascade's unknown rejection rate and
//   known-object accuracy. X is a share in [0, 1].
struct CheckSpec {
  enum class Kind { kOrder, kBaseline, kBar };
  Kind kind = Kind::kBar;
  bool mean = false;    // mean recognition instead of accuracy
  std::string subject;  // a stage setting, "unknown" or "known"
  double bar = 0.0;
};

// nullopt, with *error saying what is wrong, for anything else: a bar that
// is not a number (atof would read "abc" as 0, a bar that always passes),
// outside [0, 1], or an unknown subject.
std::optional<CheckSpec> ParseCheck(const std::string& c,
                                    const std::vector<std::string>& stages,
                                    std::string* error) {
  CheckSpec spec;
  if (c == "order" || c == "baseline") {
    spec.kind = c == "order" ? CheckSpec::Kind::kOrder
                             : CheckSpec::Kind::kBaseline;
    return spec;
  }
  const std::size_t ge = c.find(">=");
  if (ge == std::string::npos) {
    *error = "expected 'order', 'baseline' or SUBJECT>=X";
    return std::nullopt;
  }
  const std::string number = c.substr(ge + 2);
  const std::optional<double> bar = ParseCheckBar(number);
  if (!bar) {
    *error = "the bar '" + number + "' is not a number in [0, 1]";
    return std::nullopt;
  }
  spec.bar = *bar;
  spec.subject = c.substr(0, ge);
  if (spec.subject.rfind("mean:", 0) == 0) {
    spec.mean = true;
    spec.subject = spec.subject.substr(5);
  }
  const bool rate = spec.subject == "unknown" || spec.subject == "known";
  const bool stage = std::find(stages.begin(), stages.end(), spec.subject) !=
                     stages.end();
  if ((rate && spec.mean) || (!rate && !stage)) {
    *error = "'" + spec.subject +
             "' is not unknown, known, or [mean:]vfh, vfh+geometry, "
             "vfh+geometry+color";
    return std::nullopt;
  }
  return spec;
}

}  // namespace

std::optional<double> ParseCheckBar(const std::string& text) {
  char* end = nullptr;
  const double bar = std::strtod(text.c_str(), &end);
  if (text.empty() || end != text.c_str() + text.size() ||
      !(bar >= 0.0 && bar <= 1.0)) {
    return std::nullopt;
  }
  return bar;
}

int RunEval(const EvalFlags& flags) {
  const std::vector<std::string> kStages = {"vfh", "vfh+geometry",
                                            "vfh+geometry+color"};
  const std::vector<std::string> kMetrics = {"l1", "l2",   "bhattacharyya",
                                             "kl", "chi2", "hik"};
  const std::vector<std::string> stages = Expand(flags.stages, kStages);
  const std::vector<std::string> metrics = Expand(flags.metrics, kMetrics);
  for (const std::string& s : stages) {
    if (!mc::ParseStages(s)) {
      std::cerr << "mugshot: eval: unknown stages '" << s << "'\n";
      return kExitUsage;
    }
  }
  for (const std::string& m : metrics) {
    if (!mc::ParseMetric(m)) {
      std::cerr << "mugshot: eval: unknown metric '" << m << "'\n";
      return kExitUsage;
    }
  }
  if (!mc::ParseMetric(flags.matrix_metric)) {
    std::cerr << "mugshot: eval: unknown metric '" << flags.matrix_metric
              << "'\n";
    return kExitUsage;
  }
  if (flags.leave_one_out == !flags.train_dir.empty()) {
    std::cerr << "mugshot: eval: give --train DIR, or --leave-one-out\n";
    return kExitUsage;
  }
  std::vector<CheckSpec> checks;
  for (const std::string& c : flags.checks) {
    std::string why;
    auto spec = ParseCheck(c, kStages, &why);
    if (!spec) {
      std::cerr << "mugshot: eval: bad --check '" << c << "': " << why << "\n";
      return kExitUsage;
    }
    checks.push_back(*spec);
  }
  std::set<std::string> holdout(flags.holdout.begin(), flags.holdout.end());

  std::optional<std::regex> train_re, test_re;
  try {
    if (!flags.train_views.empty()) train_re.emplace(flags.train_views);
    if (!flags.test_views.empty()) test_re.emplace(flags.test_views);
  } catch (const std::regex_error& e) {
    std::cerr << "mugshot: eval: --train-views/--test-views: " << e.what()
              << "\n";
    return kExitUsage;
  }
  std::string error;
  auto test = LoadDataset(flags.test_dir, test_re ? &*test_re : nullptr, &error);
  if (!test) {
    std::cerr << "mugshot: eval: " << error << "\n";
    return kExitUsage;
  }
  std::vector<Sample> train;
  if (!flags.leave_one_out) {
    auto t = LoadDataset(flags.train_dir, train_re ? &*train_re : nullptr,
                         &error);
    if (!t) {
      std::cerr << "mugshot: eval: " << error << "\n";
      return kExitUsage;
    }
    train = std::move(*t);
  } else {
    train = *test;
  }
  // An object the test set has and the training set lacks (a sequence only
  // one elevation has) is unknown to the server: "unknown" is its right
  // answer, as for --holdout.
  if (!flags.leave_one_out) {
    std::set<std::string> trained;
    for (const Sample& t : train) {
      if (t.single_object()) trained.insert(t.objects[0].label);
    }
    for (const Sample& t : *test) {
      for (const GroundTruth& gt : t.objects) {
        if (gt.distractor || trained.count(gt.label) || holdout.count(gt.label))
          continue;
        std::cerr << "eval: " << gt.label
                  << " has no training views: counted as held out\n";
        holdout.insert(gt.label);
      }
    }
  }
  bool unknown_on = !holdout.empty();
  if (flags.unknown == "on") unknown_on = true;
  if (flags.unknown == "off") unknown_on = false;
  if (flags.max_samples > 0 && test->size() > size_t(flags.max_samples)) {
    test->resize(flags.max_samples);
  }

  mc::ClientOptions copts = flags.client_options;
  copts.timeout = std::chrono::milliseconds(
      static_cast<int64_t>(flags.timeout_s * 1000));
  auto client = mc::Client::Create(flags.server, copts);

  if (flags.reset) {
    auto objs = client->ListObjects();
    if (!objs.ok()) {
      std::cerr << "mugshot: eval: " << flags.server << ": "
                << objs.status().ToString() << "\n";
      return kExitServer;
    }
    for (const mc::ObjectInfo& o : *objs) {
      auto d = client->DeleteObject(o.name);
      if (!d.ok()) {
        std::cerr << "mugshot: eval: delete " << o.name << ": "
                  << d.status().ToString() << "\n";
        return kExitServer;
      }
    }
  }

  mc::PclAdapterOptions load_opts;
  load_opts.color_encoding = mc::ColorEncoding::kPng;  // lossless for eval
  load_opts.kind = flags.kind == "scene"     ? mc::CloudKind::kScene
                   : flags.kind == "cluster" ? mc::CloudKind::kCluster
                                             : mc::CloudKind::kAuto;

  // --- Training: single-object samples of objects not held out.
  std::vector<int> train_index;  // positions in `train` that were uploaded
  // The baselines' descriptors of each uploaded sample (same order), and of
  // each test sample.
  std::vector<BaselineFeatures> train_features, test_features;
  std::vector<int64_t> view_ids;
  {
    std::vector<int> wanted;
    for (size_t i = 0; i < train.size(); ++i) {
      const Sample& s = train[i];
      if (!s.single_object() || s.objects[0].distractor) continue;
      if (holdout.count(s.objects[0].label)) continue;
      wanted.push_back(static_cast<int>(i));
    }
    size_t pos = 0;
    bool load_failed = false;
    std::string load_error;
    auto next = [&](mc::ViewUpload* out) -> bool {
      if (pos >= wanted.size()) return false;
      const Sample& s = train[wanted[pos++]];
      auto cloud = LoadCloudFile(s.file, load_opts);
      if (!cloud.ok()) {
        load_failed = true;
        load_error = s.file + ": " + cloud.status().message();
        return false;
      }
      out->object = s.objects[0].label;
      train_features.push_back(ComputeBaselineFeatures(*cloud));
      out->cloud = std::move(*cloud);
      out->metadata = {{"file", fs::path(s.file).filename().string()}};
      return true;
    };
    mc::CallOptions call;
    call.timeout = std::chrono::milliseconds(
        static_cast<int64_t>(std::max(60.0, flags.timeout_s) * 1000 *
                             std::max<size_t>(1, wanted.size() / 20)));
    std::cerr << "eval: training on " << wanted.size() << " views\n";
    auto bulk = client->AddViews(next, {}, call);
    if (load_failed) {
      std::cerr << "mugshot: eval: " << load_error << "\n";
      return kExitUsage;
    }
    if (!bulk.ok()) {
      std::cerr << "mugshot: eval: upload: " << bulk.status().ToString()
                << "\n";
      return kExitServer;
    }
    for (const std::string& e : bulk->errors) {
      std::cerr << "eval: training view rejected: " << e << "\n";
    }
    train_index = wanted;
    view_ids = bulk->view_ids;
  }

  // Leave-one-out needs the id of the view each test sample became.
  std::map<int, int64_t> sample_view;
  for (size_t i = 0; i < train_index.size() && i < view_ids.size(); ++i) {
    sample_view[train_index[i]] = view_ids[i];
  }

  std::vector<Setting> settings;
  for (const std::string& st : stages) {
    for (const std::string& m : metrics) settings.push_back({st, m});
  }
  // The confusion matrices use matrix_metric; make sure it is swept.
  for (const std::string& st : stages) {
    Setting s{st, flags.matrix_metric};
    if (std::none_of(settings.begin(), settings.end(), [&](const Setting& x) {
          return x.key() == s.key();
        })) {
      settings.push_back(s);
    }
  }
  std::map<std::string, Tally> tallies;
  std::set<std::string> labels;
  for (const Sample& s : *test) {
    for (const GroundTruth& gt : s.objects) {
      if (!gt.distractor) labels.insert(gt.label);
    }
  }

  std::cerr << "eval: classifying " << test->size() << " samples x "
            << settings.size() << " settings\n";
  int done = 0;
  for (size_t si = 0; si < test->size(); ++si) {
    const Sample& s = (*test)[si];
    auto cloud = LoadCloudFile(s.file, load_opts);
    if (!cloud.ok()) {
      std::cerr << "mugshot: eval: " << s.file << ": "
                << cloud.status().message() << "\n";
      return kExitUsage;
    }
    int64_t removed_id = 0;
    if (flags.leave_one_out) {
      auto it = sample_view.find(static_cast<int>(si));
      if (it != sample_view.end() && it->second > 0) {
        Status st = client->DeleteView(it->second);
        if (!st.ok()) {
          std::cerr << "mugshot: eval: delete view: " << st.ToString()
                    << "\n";
          return kExitServer;
        }
        removed_id = it->second;
      }
    }
    test_features.push_back(ComputeBaselineFeatures(*cloud));
    // Compressed once for all settings (lossless PNG colour is slow to
    // encode); an input the client cannot encode fails every setting alike.
    const StatusOr<mc::EncodedCloud> encoded = mc::Client::Encode(*cloud);
    for (const Setting& set : settings) {
      mc::ClassifyOptions o;
      o.metric = *mc::ParseMetric(set.metric);
      o.stages = *mc::ParseStages(set.stages);
      o.disable_unknown = !unknown_on;
      o.include_indices = true;
      const auto t0 = std::chrono::steady_clock::now();
      auto r = encoded.ok() ? client->Classify(*encoded, o)
                            : StatusOr<mc::ClassifyResult>(encoded.status());
      const double ms = std::chrono::duration<double, std::milli>(
                            std::chrono::steady_clock::now() - t0)
                            .count();
      Tally& t = tallies[set.key()];
      std::vector<Prediction> preds;
      if (!r.ok()) {
        // A scene the server cannot read counts every object as missed.
        std::cerr << "eval: " << s.file << " [" << set.key()
                  << "]: " << r.status().ToString() << "\n";
        if (r.status().code() == StatusCode::kUnavailable ||
            r.status().code() == StatusCode::kDeadlineExceeded) {
          return kExitServer;
        }
        preds.assign(s.objects.size(), Prediction{kMissed, 0, 0});
      } else {
        preds = Predictions(s, *r);
        t.server_latency_ms.push_back(r->timings.total_ms);
      }
      t.latency_ms.push_back(ms);
      for (size_t k = 0; k < s.objects.size(); ++k) {
        const GroundTruth& gt = s.objects[k];
        const bool held = holdout.count(gt.label) > 0;
        t.Add(gt.label, preds[k].label, held, gt.distractor);
        const std::string& want = held ? std::string(kUnknown) : gt.label;
        if (!gt.distractor && preds[k].label != kMissed) {
          t.confidences.emplace_back(preds[k].confidence,
                                     preds[k].label == want);
        }
        if (!gt.distractor && preds[k].label != want) {
          t.errors.push_back(
              {s.file, gt.label, preds[k].label, preds[k].overlap});
        }
      }
    }
    if (removed_id != 0) {
      mc::ViewUpload v;
      v.object = s.objects[0].label;
      auto re = client->AddView(v.object, *cloud);
      if (!re.ok()) {
        std::cerr << "mugshot: eval: re-adding view: "
                  << re.status().ToString() << "\n";
        return kExitServer;
      }
      sample_view[static_cast<int>(si)] = re->view_id;
    }
    if (++done % 20 == 0) {
      std::cerr << "eval: " << done << "/" << test->size() << "\n";
    }
  }

  // --- PCL's tutorial method on the same split, when PCL's descriptors
  // are there (vfh-kitchen). Single-object samples of non-held-out objects
  // train it, as they train the server.
  std::optional<BaselineEntry> baseline;
  {
    std::vector<std::pair<std::string, std::vector<float>>> db;
    std::vector<int> db_sample;
    for (int i : train_index) {
      if (auto h = ReadPclVfh(train[i].file)) {
        db.emplace_back(train[i].objects[0].label, std::move(*h));
        db_sample.push_back(i);
      }
    }
    Tally t;
    int n = 0;
    for (size_t si = 0; si < test->size() && !db.empty(); ++si) {
      const Sample& s = (*test)[si];
      if (!s.single_object() || s.objects[0].distractor) continue;
      auto q = ReadPclVfh(s.file);
      if (!q) continue;
      double best = std::numeric_limits<double>::infinity();
      std::string pred = kMissed;
      for (size_t j = 0; j < db.size(); ++j) {
        if (flags.leave_one_out && db_sample[j] == static_cast<int>(si)) {
          continue;
        }
        const double d = ChiSquare(*q, db[j].second);
        if (d < best) {
          best = d;
          pred = db[j].first;
        }
      }
      t.Add(s.objects[0].label, pred, holdout.count(s.objects[0].label) > 0,
            false);
      ++n;
    }
    if (n > 0) {
      baseline = BaselineEntry{
          "PCL tutorial: PCL's VFH (`*_vfh.pcd`), chi2, 1-NN", n,
          t.accuracy(), t.mean_recognition(holdout)};
    }
  }

  // --- The plain baselines on the same split: PCL's VFH computed here, and
  // a colour histogram, each chi2 1-NN (baselines.h).
  std::vector<BaselineEntry> plain_baselines;
  {
    struct Kind {
      const char* method;
      const std::vector<float> BaselineFeatures::*field;
    };
    for (const Kind& kind :
         {Kind{"PCL's VFH (pcl::VFHEstimation, 3 cm normals), chi2, 1-NN",
               &BaselineFeatures::pcl_vfh},
          Kind{"RGB histogram (16 bins per channel), chi2, 1-NN",
               &BaselineFeatures::color}}) {
      Tally t;
      int n = 0;
      for (size_t si = 0; si < test->size() && si < test_features.size(); ++si) {
        const Sample& s = (*test)[si];
        if (!s.single_object() || s.objects[0].distractor) continue;
        const std::vector<float>& q = test_features[si].*kind.field;
        if (q.empty()) continue;
        double best = std::numeric_limits<double>::infinity();
        std::string pred = kMissed;
        for (size_t j = 0; j < train_features.size(); ++j) {
          if (flags.leave_one_out && train_index[j] == static_cast<int>(si)) {
            continue;
          }
          const std::vector<float>& m = train_features[j].*kind.field;
          if (m.size() != q.size()) continue;
          const double d = ChiSquare(q, m);
          if (d < best) {
            best = d;
            pred = train[train_index[j]].objects[0].label;
          }
        }
        t.Add(s.objects[0].label, pred, holdout.count(s.objects[0].label) > 0,
              false);
        ++n;
      }
      if (n > 0) {
        plain_baselines.push_back(BaselineEntry{
            kind.method, n, t.accuracy(), t.mean_recognition(holdout)});
      }
    }
  }

  // --- Report
  Report report;
  report.title = flags.title.empty() ? "mugshot evaluation" : flags.title;
  report.server = flags.server;
  report.train = flags.leave_one_out ? "(leave-one-view-out)" : flags.train_dir;
  report.test = flags.test_dir;
  report.train_views = static_cast<int>(train_index.size());
  report.test_samples = static_cast<int>(test->size());
  report.unknown_enabled = unknown_on;
  report.holdout.assign(holdout.begin(), holdout.end());
  report.matrix_metric = flags.matrix_metric;
  if (baseline) report.baselines.push_back(*baseline);
  report.baselines.insert(report.baselines.end(), plain_baselines.begin(),
                          plain_baselines.end());
  report.stages = stages;
  report.metrics = metrics;
  std::vector<std::string> cols(labels.begin(), labels.end());
  for (const std::string& h : holdout) {
    cols.erase(std::remove(cols.begin(), cols.end(), h), cols.end());
  }
  report.rows.assign(labels.begin(), labels.end());
  report.columns = cols;
  report.columns.push_back(kUnknown);
  report.columns.push_back(kMissed);
  for (const auto& [key, t] : tallies) {
    ReportEntry e;
    e.accuracy = t.accuracy();
    e.mean_recognition = t.mean_recognition(holdout);
    e.known_accuracy = t.known_accuracy();
    e.unknown_rate = t.unknown_rate();
    e.known_total = t.known_total;
    e.unknown_total = t.unknown_total;
    e.distractor_total = t.distractor_total;
    e.distractor_rejected = t.distractor_rejected;
    e.latency_p50_ms = Quantile(t.latency_ms, 0.5);
    e.latency_p95_ms = Quantile(t.latency_ms, 0.95);
    e.server_p50_ms = Quantile(t.server_latency_ms, 0.5);
    e.server_p95_ms = Quantile(t.server_latency_ms, 0.95);
    e.confusion = t.confusion;
    e.errors = t.errors;
    // Expected calibration error over ten equal-width confidence bins.
    e.reliability.assign(kReliabilityBins, ReliabilityBin{});
    for (const auto& [conf, right] : t.confidences) {
      const int b = std::clamp(static_cast<int>(conf * kReliabilityBins), 0,
                               kReliabilityBins - 1);
      ReliabilityBin& bin = e.reliability[b];
      bin.confidence += conf;
      bin.accuracy += right ? 1.0 : 0.0;
      ++bin.count;
    }
    for (ReliabilityBin& bin : e.reliability) {
      if (bin.count == 0) continue;
      bin.confidence /= bin.count;
      bin.accuracy /= bin.count;
      e.ece += std::fabs(bin.accuracy - bin.confidence) * bin.count /
               double(t.confidences.size());
    }
    report.entries[key] = std::move(e);
  }

  // --- Checks
  std::vector<CheckResult> results;
  auto entry = [&](const std::string& st) -> const ReportEntry* {
    auto it = report.entries.find(st + "/" + flags.matrix_metric);
    return it == report.entries.end() ? nullptr : &it->second;
  };
  for (std::size_t ci = 0; ci < checks.size(); ++ci) {
    const CheckSpec& spec = checks[ci];
    CheckResult cr{flags.checks[ci], false, ""};
    char buf[160];
    if (spec.kind == CheckSpec::Kind::kOrder) {
      const ReportEntry* a = entry("vfh");
      const ReportEntry* b = entry("vfh+geometry");
      const ReportEntry* d = entry("vfh+geometry+color");
      if (!a || !b || !d) {
        cr.detail = "needs all three stage settings";
      } else {
        cr.passed = a->mean_recognition < b->mean_recognition &&
                    b->mean_recognition < d->mean_recognition;
        std::snprintf(buf, sizeof(buf), "%.4f < %.4f < %.4f",
                      a->mean_recognition, b->mean_recognition,
                      d->mean_recognition);
        cr.detail = buf;
      }
    } else if (spec.kind == CheckSpec::Kind::kBaseline) {
      // The full meta-classifier must beat PCL's tutorial method.
      const ReportEntry* d = entry("vfh+geometry+color");
      if (!d || !baseline) {
        cr.detail = !d ? "needs vfh+geometry+color" : "no PCL descriptors";
      } else {
        cr.passed = d->accuracy > baseline->accuracy;
        std::snprintf(buf, sizeof(buf), "%.4f > %.4f (PCL tutorial)",
                      d->accuracy, baseline->accuracy);
        cr.detail = buf;
      }
    } else {
      const bool rate = spec.subject == "unknown" || spec.subject == "known";
      const ReportEntry* e = entry(rate ? "vfh+geometry+color" : spec.subject);
      if (!e && rate) e = entry(stages.back());
      if (!e) {
        cr.detail = "setting not evaluated";
      } else {
        const double value = spec.subject == "unknown" ? e->unknown_rate
                             : spec.subject == "known" ? e->known_accuracy
                             : spec.mean               ? e->mean_recognition
                                                       : e->accuracy;
        cr.passed = value >= spec.bar;
        std::snprintf(buf, sizeof(buf), "%.4f (bar %.4f)", value, spec.bar);
        cr.detail = buf;
      }
    }
    results.push_back(cr);
  }
  for (const CheckResult& cr : results) {
    report.checks.push_back({cr.check, cr.passed, cr.detail});
  }

  std::cout << RenderMarkdown(report, /*with_images=*/false);
  if (!flags.report_dir.empty()) {
    Status st = WriteReport(report, flags.report_dir);
    if (!st.ok()) {
      std::cerr << "mugshot: eval: " << flags.report_dir << ": "
                << st.message() << "\n";
      return kExitUsage;
    }
    std::cerr << "eval: report written to " << flags.report_dir
              << "/report.md\n";
  }
  bool all_passed = true;
  for (const CheckResult& cr : results) {
    std::cerr << "eval: check " << cr.check << ": "
              << (cr.passed ? "PASS" : "FAIL") << " " << cr.detail << "\n";
    all_passed = all_passed && cr.passed;
  }
  return all_passed ? kExitOk : kExitCheck;
}

}  // namespace mugshot::cli
