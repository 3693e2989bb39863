// The --check bars of `mugshot eval`: parsing them before anything is
// evaluated, and judging them against the finished report.
#include <algorithm>
#include <cstddef>
#include <cstdio>
#include <cstdlib>
#include <optional>
#include <string>
#include <vector>

#include "eval.h"
#include "eval_internal.h"
#include "report.h"

namespace mugshot::cli {

std::optional<double> ParseCheckBar(const std::string& text) {
  char* end = nullptr;
  const double bar = std::strtod(text.c_str(), &end);
  if (text.empty() || end != text.c_str() + text.size() ||
      !(bar >= 0.0 && bar <= 1.0)) {
    return std::nullopt;
  }
  return bar;
}

namespace internal {

std::optional<CheckSpec> ParseCheck(const std::string& c,
                                    const std::vector<std::string>& stages,
                                    std::string* error) {
  CheckSpec spec;
  if (c == "order" || c == "baseline") {
    spec.kind =
        c == "order" ? CheckSpec::Kind::kOrder : CheckSpec::Kind::kBaseline;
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
  const bool stage =
      std::find(stages.begin(), stages.end(), spec.subject) != stages.end();
  if ((rate && spec.mean) || (!rate && !stage)) {
    *error = "'" + spec.subject +
             "' is not unknown, known, or [mean:]vfh, vfh+geometry, "
             "vfh+geometry+color";
    return std::nullopt;
  }
  return spec;
}

std::vector<CheckResult> EvaluateChecks(
    const std::vector<CheckSpec>& checks, const std::vector<std::string>& texts,
    const Report& report, const std::string& matrix_metric,
    const std::vector<std::string>& stages,
    const std::optional<BaselineEntry>& baseline) {
  std::vector<CheckResult> results;
  auto entry = [&](const std::string& st) -> const ReportEntry* {
    auto it = report.entries.find(st + "/" + matrix_metric);
    return it == report.entries.end() ? nullptr : &it->second;
  };
  for (std::size_t ci = 0; ci < checks.size(); ++ci) {
    const CheckSpec& spec = checks[ci];
    CheckResult cr{texts[ci], false, ""};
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
  return results;
}

}  // namespace internal
}  // namespace mugshot::cli
