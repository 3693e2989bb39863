// The pieces of `mugshot eval` (eval.h) that its files share: the samples
// of a dataset, the per-setting tallies, the --check bars (eval_checks.cc)
// and the plain recognisers run beside the server (eval_baselines.cc).
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "baselines.h"
#include "report.h"

namespace mugshot::cli::internal {

// Predictions that are not object names.
inline constexpr const char* kMissed = "(missed)";
inline constexpr const char* kUnknown = "unknown";

// One object a sample holds.
struct GroundTruth {
  std::string label;            // the object's name
  bool distractor = false;      // not in the database; rejecting it is right
  std::vector<int32_t> pixels;  // sorted; empty for labelled-tree files
};

// One test or training view: a file and the objects it shows.
struct Sample {
  std::string file;                  // path of the view file
  std::vector<GroundTruth> objects;  // one for labelled-tree files
  bool single_object() const { return objects.size() == 1; }
};

// The counts of one setting (or one baseline) over the test samples, one
// ground-truth object per Add. Rates of no objects are 0.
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

// The verdict of one --check.
struct CheckResult {
  std::string check;  // the --check text as given
  bool passed = false;
  std::string detail;  // the figures compared, or why it could not be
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
                                    std::string* error);

// The result of each check (in the order given; texts: the --check
// strings, one per check) against the report's entries of the
// matrix_metric; stages: the settings swept, baseline: PCL's tutorial
// method when the data had its descriptors.
std::vector<CheckResult> EvaluateChecks(
    const std::vector<CheckSpec>& checks, const std::vector<std::string>& texts,
    const Report& report, const std::string& matrix_metric,
    const std::vector<std::string>& stages,
    const std::optional<BaselineEntry>& baseline);

// PCL's tutorial method (PCL's own `<cluster>_vfh.pcd` descriptors, chi2,
// 1-NN) on the same split: train_index lists the samples of `train` the
// server was trained on; with leave_one_out a test sample is not matched
// against itself. nullopt when no test sample has a PCL descriptor.
std::optional<BaselineEntry> PclTutorialBaseline(
    const std::vector<Sample>& train, const std::vector<int>& train_index,
    const std::vector<Sample>& test, const std::set<std::string>& holdout,
    bool leave_one_out);

// The baselines of baselines.h on the same split; train_features[j]
// describes train[train_index[j]], test_features[i] test[i]. One entry per
// baseline that could describe at least one test sample.
std::vector<BaselineEntry> PlainBaselines(
    const std::vector<Sample>& train, const std::vector<int>& train_index,
    const std::vector<BaselineFeatures>& train_features,
    const std::vector<Sample>& test,
    const std::vector<BaselineFeatures>& test_features,
    const std::set<std::string>& holdout, bool leave_one_out);

}  // namespace mugshot::cli::internal
