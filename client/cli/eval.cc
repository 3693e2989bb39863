// `mugshot eval` (eval.h): loads the datasets, trains the server, classifies
// every test sample under every setting and writes the report, pass by pass.
#include "eval.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <optional>
#include <regex>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "baselines.h"
#include "eval_internal.h"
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

using internal::CheckResult;
using internal::CheckSpec;
using internal::GroundTruth;
using internal::kMissed;
using internal::kUnknown;
using internal::Sample;
using internal::Tally;

std::vector<int32_t> DecodeRle(const json& rle) {
  std::vector<int32_t> out;
  for (size_t i = 0; i + 1 < rle.size(); i += 2) {
    const int32_t start = rle[i].get<int32_t>();
    const int32_t len = rle[i + 1].get<int32_t>();
    for (int32_t k = 0; k < len; ++k) out.push_back(start + k);
  }
  return out;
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

// What RunEval's passes hand on to each other, filled in the order they run.
struct EvalRun {
  std::vector<std::string> stages;   // the stage settings swept
  std::vector<std::string> metrics;  // the metrics swept
  std::vector<CheckSpec> checks;     // one per --check, in their order
  // --holdout, and the test objects that have no training views.
  std::set<std::string> holdout;
  std::vector<Sample> train;  // with leave_one_out, the test samples
  std::vector<Sample> test;   // at most --max-samples of them
  bool unknown_on = false;    // unknown rejection while classifying
  std::vector<int> train_index;  // positions in `train` that were uploaded
  // The baselines' descriptors of each uploaded sample (same order), and of
  // each test sample.
  std::vector<BaselineFeatures> train_features, test_features;
  std::vector<int64_t> view_ids;  // the server's id of each uploaded sample
};

// Expands --stages and --metrics and checks them, --matrix-metric, the
// choice of --train or --leave-one-out and every --check; prints the
// problem and returns kExitUsage.
int ParseSweep(const EvalFlags& flags, EvalRun* run) {
  const std::vector<std::string> kStages = {"vfh", "vfh+geometry",
                                            "vfh+geometry+color"};
  const std::vector<std::string> kMetrics = {"l1", "l2",   "bhattacharyya",
                                             "kl", "chi2", "hik"};
  run->stages = Expand(flags.stages, kStages);
  run->metrics = Expand(flags.metrics, kMetrics);
  for (const std::string& s : run->stages) {
    if (!mc::ParseStages(s)) {
      std::cerr << "mugshot: eval: unknown stages '" << s << "'\n";
      return kExitUsage;
    }
  }
  for (const std::string& m : run->metrics) {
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
  for (const std::string& c : flags.checks) {
    std::string why;
    auto spec = internal::ParseCheck(c, kStages, &why);
    if (!spec) {
      std::cerr << "mugshot: eval: bad --check '" << c << "': " << why << "\n";
      return kExitUsage;
    }
    run->checks.push_back(*spec);
  }
  run->holdout.insert(flags.holdout.begin(), flags.holdout.end());
  return kExitOk;
}

// Reads the test and training datasets with their view filters, widens the
// holdout to the objects the training set lacks and decides the unknown
// rejection; prints the problem and returns kExitUsage.
int LoadSplit(const EvalFlags& flags, EvalRun* run) {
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
  std::vector<Sample>& train = run->train;
  std::set<std::string>& holdout = run->holdout;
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
  run->unknown_on = !holdout.empty();
  if (flags.unknown == "on") run->unknown_on = true;
  if (flags.unknown == "off") run->unknown_on = false;
  if (flags.max_samples > 0 && test->size() > size_t(flags.max_samples)) {
    test->resize(flags.max_samples);
  }
  run->test = std::move(*test);
  return kExitOk;
}

// --reset: deletes every object the server stores; kExitServer on failure.
int DeleteEveryObject(const EvalFlags& flags, mc::Client* client) {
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
  return kExitOk;
}

// Uploads the training samples (single-object samples of objects not held
// out) in one stream and computes their baseline descriptors; kExitUsage
// for an unreadable file, kExitServer when the upload fails.
int Train(const EvalFlags& flags, const mc::PclAdapterOptions& load_opts,
          mc::Client* client, EvalRun* run) {
  const std::vector<Sample>& train = run->train;
  std::vector<int> wanted;
  for (size_t i = 0; i < train.size(); ++i) {
    const Sample& s = train[i];
    if (!s.single_object() || s.objects[0].distractor) continue;
    if (run->holdout.count(s.objects[0].label)) continue;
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
    run->train_features.push_back(ComputeBaselineFeatures(*cloud));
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
  run->train_index = wanted;
  run->view_ids = bulk->view_ids;
  return kExitOk;
}

// Every stage setting with every metric, and with matrix_metric.
std::vector<Setting> Settings(const EvalFlags& flags, const EvalRun& run) {
  std::vector<Setting> settings;
  for (const std::string& st : run.stages) {
    for (const std::string& m : run.metrics) settings.push_back({st, m});
  }
  // The confusion matrices use matrix_metric; make sure it is swept.
  for (const std::string& st : run.stages) {
    Setting s{st, flags.matrix_metric};
    if (std::none_of(settings.begin(), settings.end(), [&](const Setting& x) {
          return x.key() == s.key();
        })) {
      settings.push_back(s);
    }
  }
  return settings;
}

// Classifies one sample (encoded: its cloud, or why it cannot be sent)
// under one setting and adds the result to the setting's tally; kExitServer
// when the server is down or too slow, which ends the evaluation.
int ClassifySetting(const Sample& s, const Setting& set,
                    const StatusOr<mc::EncodedCloud>& encoded,
                    bool unknown_on, const std::set<std::string>& holdout,
                    mc::Client* client, std::map<std::string, Tally>* tallies) {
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
  Tally& t = (*tallies)[set.key()];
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
  return kExitOk;
}

// Classifies every test sample under every setting into *tallies; with
// leave_one_out each sample's own view is deleted from the server first and
// added back after. kExitUsage for an unreadable file, kExitServer when the
// server fails.
int ClassifyAll(const EvalFlags& flags, const mc::PclAdapterOptions& load_opts,
                const std::vector<Setting>& settings, mc::Client* client,
                EvalRun* run, std::map<std::string, Tally>* tallies) {
  const std::vector<Sample>* test = &run->test;
  // Leave-one-out needs the id of the view each test sample became.
  std::map<int, int64_t> sample_view;
  for (size_t i = 0; i < run->train_index.size() && i < run->view_ids.size(); ++i) {
    sample_view[run->train_index[i]] = run->view_ids[i];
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
    run->test_features.push_back(ComputeBaselineFeatures(*cloud));
    // Compressed once for all settings (lossless PNG colour is slow to
    // encode); an input the client cannot encode fails every setting alike.
    const StatusOr<mc::EncodedCloud> encoded = mc::Client::Encode(*cloud);
    for (const Setting& set : settings) {
      const int rc = ClassifySetting(s, set, encoded, run->unknown_on,
                                     run->holdout, client, tallies);
      if (rc != kExitOk) return rc;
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
  return kExitOk;
}

// The report's figures of one setting's tally.
ReportEntry EntryOf(const Tally& t, const std::set<std::string>& holdout) {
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
  return e;
}

// The report of the run: the split, the baselines, and an entry per
// setting (its key "stages/metric"); the checks come later.
Report BuildReport(const EvalFlags& flags, const EvalRun& run,
                   const std::map<std::string, Tally>& tallies,
                   const std::optional<BaselineEntry>& baseline,
                   const std::vector<BaselineEntry>& plain_baselines) {
  std::set<std::string> labels;
  for (const Sample& s : run.test) {
    for (const GroundTruth& gt : s.objects) {
      if (!gt.distractor) labels.insert(gt.label);
    }
  }
  Report report;
  report.title = flags.title.empty() ? "mugshot evaluation" : flags.title;
  report.server = flags.server;
  report.train = flags.leave_one_out ? "(leave-one-view-out)" : flags.train_dir;
  report.test = flags.test_dir;
  report.train_views = static_cast<int>(run.train_index.size());
  report.test_samples = static_cast<int>(run.test.size());
  report.unknown_enabled = run.unknown_on;
  report.holdout.assign(run.holdout.begin(), run.holdout.end());
  report.matrix_metric = flags.matrix_metric;
  if (baseline) report.baselines.push_back(*baseline);
  report.baselines.insert(report.baselines.end(), plain_baselines.begin(),
                          plain_baselines.end());
  report.stages = run.stages;
  report.metrics = run.metrics;
  std::vector<std::string> cols(labels.begin(), labels.end());
  for (const std::string& h : run.holdout) {
    cols.erase(std::remove(cols.begin(), cols.end(), h), cols.end());
  }
  report.rows.assign(labels.begin(), labels.end());
  report.columns = cols;
  report.columns.push_back(kUnknown);
  report.columns.push_back(kMissed);
  for (const auto& [key, t] : tallies) {
    report.entries[key] = EntryOf(t, run.holdout);
  }
  return report;
}

}  // namespace

int RunEval(const EvalFlags& flags) {
  EvalRun run;
  if (const int rc = ParseSweep(flags, &run); rc != kExitOk) return rc;
  if (const int rc = LoadSplit(flags, &run); rc != kExitOk) return rc;

  mc::ClientOptions copts = flags.client_options;
  copts.timeout = std::chrono::milliseconds(
      static_cast<int64_t>(flags.timeout_s * 1000));
  auto client = mc::Client::Create(flags.server, copts);

  if (flags.reset) {
    if (const int rc = DeleteEveryObject(flags, client.get()); rc != kExitOk) {
      return rc;
    }
  }

  mc::PclAdapterOptions load_opts;
  load_opts.color_encoding = mc::ColorEncoding::kPng;  // lossless for eval
  load_opts.kind = flags.kind == "scene"     ? mc::CloudKind::kScene
                   : flags.kind == "cluster" ? mc::CloudKind::kCluster
                                             : mc::CloudKind::kAuto;
  if (const int rc = Train(flags, load_opts, client.get(), &run);
      rc != kExitOk) {
    return rc;
  }

  const std::vector<Setting> settings = Settings(flags, run);
  std::map<std::string, Tally> tallies;
  if (const int rc =
          ClassifyAll(flags, load_opts, settings, client.get(), &run, &tallies);
      rc != kExitOk) {
    return rc;
  }

  // PCL's tutorial method on the same split, when PCL's descriptors are
  // there (vfh-kitchen), and the plain baselines: PCL's VFH computed here
  // and a colour histogram, each chi2 1-NN (baselines.h).
  const std::optional<BaselineEntry> baseline = internal::PclTutorialBaseline(
      run.train, run.train_index, run.test, run.holdout, flags.leave_one_out);
  const std::vector<BaselineEntry> plain_baselines = internal::PlainBaselines(
      run.train, run.train_index, run.train_features, run.test,
      run.test_features, run.holdout, flags.leave_one_out);

  Report report = BuildReport(flags, run, tallies, baseline, plain_baselines);
  const std::vector<CheckResult> results =
      internal::EvaluateChecks(run.checks, flags.checks, report,
                               flags.matrix_metric, run.stages, baseline);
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
