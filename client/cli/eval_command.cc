// `mugshot eval`'s flags: registers EvalFlags (eval.h) with CLI11 and runs
// the recognition evaluation (eval.h) or, with --segmentation, the
// segmentation evaluation (seg_eval.h).
#include <CLI/CLI.hpp>
#include <memory>

#include "command.h"
#include "eval.h"
#include "seg_eval.h"

namespace mugshot::cli {

Command MakeEvalCommand(CLI::App* parent) {
  auto f = std::make_shared<EvalFlags>();
  CLI::App* eval = parent->add_subcommand(
      "eval",
      "Train the server on one dataset, classify another, report "
      "confusion matrices and accuracy per metric");
  eval->add_option("--train", f->train_dir,
                   "Training dataset (synth folder or DIR/<object>/<views>)");
  eval->add_option("--test", f->test_dir, "Test dataset")->required();
  eval->add_flag("--leave-one-out", f->leave_one_out,
                 "Leave-one-view-out on the --test folder alone");
  eval->add_option("--holdout", f->holdout,
                   "Object never uploaded; 'unknown' is the right answer")
      ->delimiter(',');
  eval->add_option("--metrics", f->metrics, "Metrics to sweep, or 'all'")
      ->delimiter(',')
      ->capture_default_str();
  eval->add_option("--stages", f->stages, "Stage settings to sweep, or 'all'")
      ->delimiter(',')
      ->capture_default_str();
  eval->add_option("--matrix-metric", f->matrix_metric,
                   "Metric of the confusion matrices")
      ->capture_default_str();
  eval->add_option("--unknown", f->unknown,
                   "Unknown rejection: auto (on with --holdout), on, off")
      ->check(CLI::IsMember({"auto", "on", "off"}))
      ->capture_default_str();
  eval->add_option("--report", f->report_dir,
                   "Write report.md, report.json and SVG heatmaps here");
  eval->add_flag("--reset", f->reset,
                 "Delete every object on the server before training");
  eval->add_option("--title", f->title, "Report title");
  eval->add_option("--check", f->checks,
                   "Bar to enforce (exit 3 if missed): 'STAGES>=X', "
                   "'mean:STAGES>=X', 'unknown>=X', 'known>=X', 'order', "
                   "'baseline' (vfh+geometry+color beats PCL's tutorial "
                   "method, when the data has PCL's *_vfh.pcd)");
  eval->add_option("--max-samples", f->max_samples,
                   "Classify at most this many test samples (0 = all)");
  eval->add_option("--train-views", f->train_views,
                   "Train only on view files whose name matches this "
                   "regular expression (ECMAScript, searched), e.g. "
                   "'_1_[0-9]+_crop' for one wrgbd sequence");
  eval->add_option("--test-views", f->test_views,
                   "Classify only view files whose name matches this "
                   "regular expression");
  eval->add_option("--kind", f->kind,
                   "How the server reads each view: auto|scene|cluster "
                   "(object crops: cluster = the masked object, scene = the "
                   "whole crop)")
      ->check(CLI::IsMember({"auto", "scene", "cluster"}))
      ->capture_default_str();
  eval->add_flag("--segmentation", f->segmentation,
                 "Score the server's scene segmentation on labelled .pcd "
                 "frames under --test (a per-point 'label' field, as the "
                 "Object Segmentation Database's): coverage at IoU >= 0.5, "
                 "mean IoU, over-/under-segmentation, a PNG per frame");
  eval->add_option("--seg-baselines", f->seg_baselines,
                   "With --segmentation: also run PCL's segmenters on the "
                   "same frames (on|off)")
      ->check(CLI::IsMember({"on", "off"}))
      ->capture_default_str();
  return {eval, [f](const Globals& g) {
            f->server = g.server;
            f->timeout_s = g.timeout_s;
            f->client_options = internal::ClientOptionsOf(g);
            return f->segmentation ? RunSegmentationEval(*f) : RunEval(*f);
          }};
}

}  // namespace mugshot::cli
