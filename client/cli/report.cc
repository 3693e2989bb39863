// The report of `mugshot eval` (report.h): markdown, SVG heatmaps and
// reliability diagrams, and report.json.
#include "report.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <ostream>
#include <set>
#include <sstream>

namespace mugshot::cli {
namespace {

namespace fs = std::filesystem;

std::string Pct(double v) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.2f%%", 100.0 * v);
  return buf;
}

std::string Fixed(double v, int digits) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.*f", digits, v);
  return buf;
}

std::string SvgName(const std::string& stages,
                    const std::string& kind = "confusion") {
  std::string s = stages;
  std::replace(s.begin(), s.end(), '+', '_');
  return kind + "_" + s + ".svg";
}

std::string XmlEscape(const std::string& s) {
  std::string out;
  for (char c : s) {
    switch (c) {
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '&': out += "&amp;"; break;
      case '"': out += "&quot;"; break;
      default: out += c;
    }
  }
  return out;
}

// Row-normalised percentage of a confusion cell.
double RowShare(const ReportEntry& e, const std::string& row,
                const std::string& col) {
  auto r = e.confusion.find(row);
  if (r == e.confusion.end()) return 0;
  int total = 0;
  for (const auto& [c, n] : r->second) total += n;
  auto c = r->second.find(col);
  return total && c != r->second.end() ? double(c->second) / total : 0.0;
}

// The confusion matrix of one stage setting (entry e, of the matrix
// metric), its distractors and its reliability table.
void RenderConfusionSection(std::ostream& md, const Report& r,
                            const std::string& st, const ReportEntry& e,
                            bool with_images) {
  md << "\n## Confusion matrix: " << st << " (" << r.matrix_metric
     << "), % of each true object\n\n";
  if (with_images) md << "![" << st << "](" << SvgName(st) << ")\n\n";
  md << "| truth \\ predicted |";
  for (const auto& c : r.columns) md << " " << c << " |";
  md << "\n|---|";
  for (size_t i = 0; i < r.columns.size(); ++i) md << "---|";
  md << "\n";
  for (const auto& row : r.rows) {
    md << "| **" << row << "** |";
    for (const auto& c : r.columns) {
      const double v = RowShare(e, row, c);
      md << " " << (v == 0 ? std::string("") : Fixed(100 * v, 1)) << " |";
    }
    md << "\n";
  }
  if (e.distractor_total) {
    md << "\nDistractors rejected (unknown or not segmented): "
       << e.distractor_rejected << "/" << e.distractor_total << "\n";
  }
  int returned = 0;
  for (const ReliabilityBin& b : e.reliability) returned += b.count;
  if (returned > 0) {
    md << "\nConfidence calibration: expected calibration error (ECE) "
       << Fixed(e.ece, 3) << " over " << returned
       << " returned labels (10 equal-width bins).\n\n";
    if (with_images) {
      md << "![reliability " << st << "](" << SvgName(st, "reliability")
         << ")\n\n";
    }
    md << "| confidence | labels | mean confidence | right |\n";
    md << "|---|---|---|---|\n";
    for (size_t b = 0; b < e.reliability.size(); ++b) {
      const ReliabilityBin& bin = e.reliability[b];
      if (bin.count == 0) continue;
      md << "| " << Fixed(double(b) / e.reliability.size(), 1) << "-"
         << Fixed(double(b + 1) / e.reliability.size(), 1) << " | "
         << bin.count << " | " << Fixed(bin.confidence, 3) << " | "
         << Pct(bin.accuracy) << " |\n";
    }
  }
}

}  // namespace

std::string RenderMarkdown(const Report& r, bool with_images) {
  std::ostringstream md;
  md << "# " << r.title << "\n\n";
  md << "- train: `" << r.train << "` (" << r.train_views << " views)\n";
  md << "- test: `" << r.test << "` (" << r.test_samples << " samples)\n";
  md << "- unknown rejection: " << (r.unknown_enabled ? "on" : "off");
  if (!r.holdout.empty()) {
    md << "; held out (never uploaded):";
    for (const auto& h : r.holdout) md << " `" << h << "`";
  }
  md << "\n\n";

  md << "## Recognition per stage setting (metric " << r.matrix_metric
     << ")\n\n";
  md << "| stages | mean recognition | accuracy | known objects | known as "
        "unknown | unknown rate | ECE | p50 ms | p95 ms | server p50 ms |\n";
  md << "|---|---|---|---|---|---|---|---|---|---|\n";
  const std::set<std::string> held(r.holdout.begin(), r.holdout.end());
  for (const auto& st : r.stages) {
    auto it = r.entries.find(st + "/" + r.matrix_metric);
    if (it == r.entries.end()) continue;
    const ReportEntry& e = it->second;
    int known_unknown = 0;
    for (const auto& [truth, row] : e.confusion) {
      if (held.count(truth)) continue;
      auto u = row.find("unknown");
      if (u != row.end()) known_unknown += u->second;
    }
    md << "| " << st << " | " << Pct(e.mean_recognition) << " | "
       << Pct(e.accuracy) << " | " << Pct(e.known_accuracy) << " ("
       << e.known_total << ") | "
       << (e.known_total ? Pct(double(known_unknown) / e.known_total)
                         : std::string("-"))
       << " | "
       << (e.unknown_total ? Pct(e.unknown_rate) + " (" +
                                 std::to_string(e.unknown_total) + ")"
                           : std::string("-"))
       << " | " << Fixed(e.ece, 3) << " | " << Fixed(e.latency_p50_ms, 1)
       << " | "
       << Fixed(e.latency_p95_ms, 1) << " | " << Fixed(e.server_p50_ms, 1)
       << " |\n";
  }
  md << "\np50/p95 ms: one Classify round trip of the sample, already "
        "encoded (`Client::Encode`, once for all settings); server p50 ms: "
        "the server's own time for it.\n";
  if (!r.baselines.empty()) {
    md << "\n## Baselines in the same run\n\n";
    md << "| method | samples | mean recognition | accuracy |\n";
    md << "|---|---|---|---|\n";
    for (const BaselineEntry& b : r.baselines) {
      md << "| " << b.method << " | " << b.samples << " | "
         << Pct(b.mean_recognition) << " | " << Pct(b.accuracy) << " |\n";
    }
  }
  md << "\n## Accuracy per distance metric (role of the paper's Table 2)\n\n";
  md << "| metric |";
  for (const auto& st : r.stages) md << " " << st << " |";
  md << "\n|---|";
  for (size_t i = 0; i < r.stages.size(); ++i) md << "---|";
  md << "\n";
  for (const auto& m : r.metrics) {
    md << "| " << m << " |";
    for (const auto& st : r.stages) {
      auto it = r.entries.find(st + "/" + m);
      md << " " << (it == r.entries.end() ? "-" : Pct(it->second.accuracy))
         << " |";
    }
    md << "\n";
  }
  for (const auto& st : r.stages) {
    auto it = r.entries.find(st + "/" + r.matrix_metric);
    if (it == r.entries.end()) continue;
    RenderConfusionSection(md, r, st, it->second, with_images);
  }
  // The errors of the full meta-classifier (the last stage setting), so a
  // reader can open the frames; every setting's list is in report.json.
  if (!r.stages.empty()) {
    auto it = r.entries.find(r.stages.back() + "/" + r.matrix_metric);
    if (it != r.entries.end() && !it->second.errors.empty()) {
      const auto& errors = it->second.errors;
      constexpr size_t kShown = 30;
      md << "\n## Errors: " << r.stages.back() << " (" << r.matrix_metric
         << ")\n\n";
      md << "| sample | truth | predicted | pixels covered |\n";
      md << "|---|---|---|---|\n";
      for (size_t i = 0; i < errors.size() && i < kShown; ++i) {
        const ReportError& er = errors[i];
        md << "| `" << fs::path(er.file).filename().string() << "` | "
           << er.truth << " | " << er.predicted << " | "
           << Fixed(100 * er.overlap, 0) << "% |\n";
      }
      if (errors.size() > kShown) {
        md << "\n" << errors.size() - kShown << " more in report.json.\n";
      }
    }
  }
  if (!r.checks.empty()) {
    md << "\n## Checks\n\n";
    for (const auto& c : r.checks) {
      md << "- `" << c.check << "`: " << (c.passed ? "PASS" : "FAIL") << " "
         << c.detail << "\n";
    }
  }
  return md.str();
}

std::string RenderSvg(const Report& r, const std::string& key) {
  auto it = r.entries.find(key);
  if (it == r.entries.end()) return "";
  const ReportEntry& e = it->second;
  const int cell = 56, left = 170, top = 150;
  const int w = left + cell * static_cast<int>(r.columns.size()) + 20;
  const int h = top + cell * static_cast<int>(r.rows.size()) + 40;
  std::ostringstream s;
  s << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << w
    << "\" height=\"" << h << "\" font-family=\"sans-serif\" font-size=\"12\">\n";
  s << "<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n";
  s << "<text x=\"10\" y=\"20\" font-size=\"15\" font-weight=\"bold\">"
    << XmlEscape(key) << " - mean recognition " << Pct(e.mean_recognition)
    << "</text>\n";
  s << "<text x=\"" << left << "\" y=\"42\">predicted</text>\n";
  s << "<text x=\"10\" y=\"" << top - 8 << "\">truth</text>\n";
  for (size_t c = 0; c < r.columns.size(); ++c) {
    const int x = left + static_cast<int>(c) * cell + cell / 2;
    s << "<text transform=\"translate(" << x << "," << top - 8
      << ") rotate(-50)\">" << XmlEscape(r.columns[c]) << "</text>\n";
  }
  for (size_t i = 0; i < r.rows.size(); ++i) {
    const int y = top + static_cast<int>(i) * cell;
    s << "<text x=\"10\" y=\"" << y + cell / 2 + 4 << "\">"
      << XmlEscape(r.rows[i]) << "</text>\n";
    for (size_t c = 0; c < r.columns.size(); ++c) {
      const double v = RowShare(e, r.rows[i], r.columns[c]);
      const bool diag = r.rows[i] == r.columns[c] ||
                        (r.columns[c] == "unknown" &&
                         std::find(r.holdout.begin(), r.holdout.end(),
                                   r.rows[i]) != r.holdout.end());
      // Correct cells in blue, errors in red; intensity is the share.
      const int shade = static_cast<int>(255 - 200 * v);
      char fill[32];
      if (diag) {
        std::snprintf(fill, sizeof(fill), "rgb(%d,%d,255)", shade, shade);
      } else {
        std::snprintf(fill, sizeof(fill), "rgb(255,%d,%d)", shade, shade);
      }
      const int x = left + static_cast<int>(c) * cell;
      s << "<rect x=\"" << x << "\" y=\"" << y << "\" width=\"" << cell
        << "\" height=\"" << cell << "\" fill=\"" << fill
        << "\" stroke=\"#ccc\"/>\n";
      if (v > 0) {
        s << "<text x=\"" << x + cell / 2 << "\" y=\"" << y + cell / 2 + 4
          << "\" text-anchor=\"middle\" fill=\"" << (v > 0.6 ? "white" : "black")
          << "\">" << Fixed(100 * v, v >= 0.995 ? 0 : 1) << "</text>\n";
      }
    }
  }
  s << "</svg>\n";
  return s.str();
}

std::string RenderReliabilitySvg(const Report& r, const std::string& key) {
  auto it = r.entries.find(key);
  if (it == r.entries.end()) return "";
  const ReportEntry& e = it->second;
  int returned = 0;
  for (const ReliabilityBin& b : e.reliability) returned += b.count;
  if (returned == 0) return "";
  constexpr int kSize = 300, kPad = 40;
  auto x = [&](double v) { return kPad + v * kSize; };
  auto y = [&](double v) { return kPad + (1.0 - v) * kSize; };
  std::ostringstream s;
  s << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << kSize + 2 * kPad
    << "\" height=\"" << kSize + 2 * kPad << "\" font-family=\"sans-serif\" "
    << "font-size=\"11\">\n";
  s << "<rect x=\"" << kPad << "\" y=\"" << kPad << "\" width=\"" << kSize
    << "\" height=\"" << kSize << "\" fill=\"none\" stroke=\"#888\"/>\n";
  const double w = 1.0 / e.reliability.size();
  for (size_t b = 0; b < e.reliability.size(); ++b) {
    const ReliabilityBin& bin = e.reliability[b];
    if (bin.count == 0) continue;
    s << "<rect x=\"" << x(b * w) + 1 << "\" y=\"" << y(bin.accuracy)
      << "\" width=\"" << w * kSize - 2 << "\" height=\""
      << bin.accuracy * kSize << "\" fill=\"#4a7ebb\"><title>" << bin.count
      << " labels, mean confidence " << Fixed(bin.confidence, 3) << ", "
      << Pct(bin.accuracy) << " right</title></rect>\n";
  }
  s << "<line x1=\"" << x(0) << "\" y1=\"" << y(0) << "\" x2=\"" << x(1)
    << "\" y2=\"" << y(1) << "\" stroke=\"#c33\" stroke-dasharray=\"4\"/>\n";
  s << "<text x=\"" << kPad + kSize / 2 << "\" y=\"" << kSize + 2 * kPad - 10
    << "\" text-anchor=\"middle\">confidence</text>\n";
  s << "<text x=\"12\" y=\"" << kPad + kSize / 2
    << "\" transform=\"rotate(-90 12 " << kPad + kSize / 2
    << ")\" text-anchor=\"middle\">share right</text>\n";
  s << "<text x=\"" << kPad << "\" y=\"" << kPad - 10 << "\">"
    << XmlEscape(key) << ": ECE " << Fixed(e.ece, 3) << "</text>\n";
  s << "</svg>\n";
  return s.str();
}

Status WriteReport(const Report& r, const std::string& dir) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) return InvalidArgumentError("cannot create: " + ec.message());
  {
    std::ofstream md(fs::path(dir) / "report.md");
    md << RenderMarkdown(r, /*with_images=*/true);
    if (!md) return InternalError("cannot write report.md");
  }
  for (const auto& st : r.stages) {
    const std::string svg = RenderSvg(r, st + "/" + r.matrix_metric);
    if (svg.empty()) continue;
    std::ofstream f(fs::path(dir) / SvgName(st));
    f << svg;
    if (!f) return InternalError("cannot write " + SvgName(st));
    const std::string rel =
        RenderReliabilitySvg(r, st + "/" + r.matrix_metric);
    if (rel.empty()) continue;
    std::ofstream g(fs::path(dir) / SvgName(st, "reliability"));
    g << rel;
    if (!g) return InternalError("cannot write " + SvgName(st, "reliability"));
  }
  nlohmann::json j;
  j["title"] = r.title;
  j["train"] = r.train;
  j["test"] = r.test;
  j["train_views"] = r.train_views;
  j["test_samples"] = r.test_samples;
  j["unknown_enabled"] = r.unknown_enabled;
  j["holdout"] = r.holdout;
  j["matrix_metric"] = r.matrix_metric;
  for (const BaselineEntry& b : r.baselines) {
    j["baselines"].push_back({{"method", b.method},
                              {"samples", b.samples},
                              {"accuracy", b.accuracy},
                              {"mean_recognition", b.mean_recognition}});
  }
  for (const auto& [key, e] : r.entries) {
    nlohmann::json je;
    je["accuracy"] = e.accuracy;
    je["mean_recognition"] = e.mean_recognition;
    je["known_accuracy"] = e.known_accuracy;
    je["unknown_rate"] = e.unknown_rate;
    je["known_total"] = e.known_total;
    je["unknown_total"] = e.unknown_total;
    je["distractor_total"] = e.distractor_total;
    je["distractor_rejected"] = e.distractor_rejected;
    je["latency_p50_ms"] = e.latency_p50_ms;
    je["latency_p95_ms"] = e.latency_p95_ms;
    je["server_p50_ms"] = e.server_p50_ms;
    je["server_p95_ms"] = e.server_p95_ms;
    je["confusion"] = e.confusion;
    je["ece"] = e.ece;
    je["reliability"] = nlohmann::json::array();
    for (const ReliabilityBin& b : e.reliability) {
      je["reliability"].push_back({{"count", b.count},
                                   {"confidence", b.confidence},
                                   {"accuracy", b.accuracy}});
    }
    je["errors"] = nlohmann::json::array();
    for (const ReportError& er : e.errors) {
      je["errors"].push_back({{"file", er.file},
                              {"truth", er.truth},
                              {"predicted", er.predicted},
                              {"overlap", er.overlap}});
    }
    j["settings"][key] = je;
  }
  for (const auto& c : r.checks) {
    j["checks"].push_back(
        {{"check", c.check}, {"passed", c.passed}, {"detail", c.detail}});
  }
  std::ofstream f(fs::path(dir) / "report.json");
  f << j.dump(2) << "\n";
  if (!f) return InternalError("cannot write report.json");
  return OkStatus();
}

}  // namespace mugshot::cli
