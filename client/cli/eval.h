// `mugshot eval`: the paper's experiments (Tables 2-5) against a running
// mugshotd. Trains the server from one dataset folder, classifies another
// (or does leave-one-view-out on one folder), and writes a report:
// confusion matrices per stage setting, accuracy per distance metric, the
// unknown-object rate and request latency, as markdown + SVG heatmaps +
// machine-readable JSON.
//
// A dataset folder is either
//   * a `mugshot synth` folder (manifest.json with per-object pixel ground
//     truth; multi-object scenes are scored per object by pixel overlap), or
//   * a labelled tree DIR/<object name>/<view files>, one object per file
//     (the largest returned object is the prediction). A view file is a
//     .pcd, a .ply or an object crop's <view>_crop.png (crop_input.h).
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "mugshot/client/client.h"

namespace mugshot::cli {

struct EvalFlags {
  std::string server;
  double timeout_s = 60.0;
  // TLS and token of the global flags; timeout_s overrides its timeout.
  mugshot::client::ClientOptions client_options;
  std::string train_dir;  // empty with leave_one_out
  std::string test_dir;   // or the single folder with leave_one_out
  bool leave_one_out = false;
  // Objects never uploaded: returning "unknown" for them is correct.
  std::vector<std::string> holdout;
  // "all" or a list of metric names / stage names to sweep.
  std::vector<std::string> metrics{"all"};
  std::vector<std::string> stages{"all"};
  std::string matrix_metric = "chi2";  // metric of the confusion matrices
  // auto: unknown rejection on exactly when there are holdout objects.
  std::string unknown = "auto";
  std::string report_dir;  // where report.md, report.json, *.svg go
  bool reset = false;      // delete every object on the server first
  std::string title;
  // Bars, e.g. "vfh+geometry+color>=0.99", "mean:vfh+geometry+color>=0.99",
  // "unknown>=0.95", "known>=0.97", "order" (vfh < +geometry < +color).
  std::vector<std::string> checks;
  int max_samples = 0;  // 0 = all
  // ECMAScript regular expressions searched in each view file's name of a
  // labelled tree (empty = every view): train on one sequence, test on
  // another. With leave_one_out, test_views selects the folder's views.
  std::string train_views;
  std::string test_views;
  std::string kind = "auto";  // auto | scene | cluster, as --kind
  // Score the server's scene segmentation on labelled frames instead
  // (seg_eval.h); seg_baselines "on" also runs PCL's segmenters.
  bool segmentation = false;
  std::string seg_baselines = "on";
};

// Returns the process exit code: 0 ok, 1 server error, 2 usage/data error
// (a malformed --check among them, before anything is evaluated), 3 a
// --check bar was missed.
int RunEval(const EvalFlags& flags);

// The X of a --check bar "...>=X": a number in [0, 1] that is all of `text`;
// nullopt otherwise (atof would read "abc" as a bar of 0 that always passes).
std::optional<double> ParseCheckBar(const std::string& text);

}  // namespace mugshot::cli
