// The evaluation report of `mugshot eval`: markdown tables, SVG heatmaps of
// the confusion matrices, and report.json with every figure (what CI checks).
#pragma once

#include <map>
#include <string>
#include <vector>

#include "mugshot/core/status.h"

namespace mugshot::cli {

// One wrongly recognised (or missed) object, so a reader can open the frame.
struct ReportError {
  std::string file;
  std::string truth, predicted;  // predicted may be "unknown" or "(missed)"
  // Share of the object's ground-truth pixels covered by the best-matching
  // returned object (1 for labelled-tree samples, which have no pixels).
  double overlap = 0;
};

// One bin of a reliability diagram: the returned labels whose confidence
// fell in [b / kReliabilityBins, (b + 1) / kReliabilityBins).
inline constexpr int kReliabilityBins = 10;
struct ReliabilityBin {
  int count = 0;
  double confidence = 0;  // mean confidence of the bin
  double accuracy = 0;    // share of them that were right
};

struct ReportEntry {
  double accuracy = 0;          // correct / all non-distractor objects
  double mean_recognition = 0;  // mean of per-class rates (paper's mean)
  double known_accuracy = 0;
  double unknown_rate = 0;  // held-out objects returned as "unknown"
  int known_total = 0, unknown_total = 0;
  int distractor_total = 0, distractor_rejected = 0;
  double latency_p50_ms = 0, latency_p95_ms = 0;  // client wall time
  double server_p50_ms = 0, server_p95_ms = 0;    // server-side total
  std::map<std::string, std::map<std::string, int>> confusion;
  std::vector<ReportError> errors;  // in test-sample order
  // Expected calibration error: sum over the bins of |accuracy - confidence|
  // weighted by the bin's share of the returned labels ("unknown" counts
  // as a label; missed objects have none).
  double ece = 0;
  std::vector<ReliabilityBin> reliability;  // kReliabilityBins bins
};

struct ReportCheck {
  std::string check;
  bool passed = false;
  std::string detail;
};

// A plain recogniser on the same samples and split, run by `mugshot eval`
// itself (no server; leave-one-out when eval runs leave-one-out): PCL's
// tutorial method (the descriptors PCL computed, `<cluster>_vfh.pcd`
// beside each cluster, chi2, 1-nearest neighbour) where the data has them,
// and the baselines of baselines.h on every cluster sample.
struct BaselineEntry {
  std::string method;
  int samples = 0;  // test samples that had a PCL descriptor
  double accuracy = 0;
  double mean_recognition = 0;
};

struct Report {
  std::string title, server, train, test;
  int train_views = 0, test_samples = 0;
  bool unknown_enabled = false;
  std::vector<std::string> holdout;
  std::string matrix_metric;
  std::vector<std::string> stages, metrics;
  std::vector<std::string> rows, columns;  // confusion-matrix labels
  std::map<std::string, ReportEntry> entries;  // key "stages/metric"
  std::vector<ReportCheck> checks;
  std::vector<BaselineEntry> baselines;  // empty when no data for one
};

std::string RenderMarkdown(const Report& report, bool with_images);
// Confusion matrix as an SVG heatmap (rows truth, columns prediction, %).
std::string RenderSvg(const Report& report, const std::string& key);
// Reliability diagram (accuracy against confidence per bin, the diagonal
// for reference) as SVG; empty when the setting returned no label.
std::string RenderReliabilitySvg(const Report& report, const std::string& key);
// Writes report.md, report.json, confusion_<stages>.svg and
// reliability_<stages>.svg into dir.
Status WriteReport(const Report& report, const std::string& dir);

}  // namespace mugshot::cli
