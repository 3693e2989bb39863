// `mugshot eval --segmentation` (seg_eval.h): labelled frames through the
// server and PCL's segmenters, scored, drawn and reported, pass by pass.
#include "seg_eval.h"

#include <pcl/PCLPointCloud2.h>
#include <pcl/conversions.h>
#include <pcl/io/pcd_io.h>
#include <pcl/point_types.h>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <optional>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

#include "image_io.h"
#include "input.h"
#include "mugshot/client/client.h"
#include "seg_baselines.h"
#include "seg_score.h"

namespace mugshot::cli {
namespace {

namespace fs = std::filesystem;
namespace mc = mugshot::client;
using json = nlohmann::json;

constexpr int kExitOk = 0;
constexpr int kExitServer = 1;
constexpr int kExitUsage = 2;
constexpr int kExitCheck = 3;
// Every segment the server finds (its own cap is higher than any table's
// object count): the score takes each object's best one.
constexpr uint32_t kMaxObjects = 256;

struct LabelledFrame {
  std::string file;
  FramePoints points;
  std::vector<int> truth;  // object id per point, 0 = none
};

// Organized .pcd files with a `label` field under dir, in name order.
std::vector<fs::path> FrameFiles(const fs::path& dir, const std::regex* views) {
  std::vector<fs::path> files;
  std::error_code ec;
  for (auto it = fs::recursive_directory_iterator(dir, ec);
       it != fs::recursive_directory_iterator(); it.increment(ec)) {
    if (ec) break;
    if (!it->is_regular_file()) continue;
    const fs::path& p = it->path();
    std::string ext = p.extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(), ::tolower);
    if (ext != ".pcd") continue;
    if (views && !std::regex_search(p.filename().string(), *views)) continue;
    files.push_back(p);
  }
  std::sort(files.begin(), files.end());
  return files;
}

std::optional<LabelledFrame> LoadLabelledFrame(const fs::path& path,
                                               std::string* error) {
  pcl::PCLPointCloud2 blob;
  if (pcl::io::loadPCDFile(path.string(), blob) != 0) {
    *error = "cannot read the PCD file";
    return std::nullopt;
  }
  if (pcl::getFieldIndex(blob, "label") < 0) {
    *error = "has no per-point 'label' field (ground truth)";
    return std::nullopt;
  }
  if (blob.height <= 1) {
    *error = "is not organized (height 1): segmentation frames are images";
    return std::nullopt;
  }
  pcl::PointCloud<pcl::PointXYZRGBL> cloud;
  pcl::fromPCLPointCloud2(blob, cloud);
  LabelledFrame f;
  f.file = path.string();
  f.points.width = static_cast<int>(cloud.width);
  f.points.height = static_cast<int>(cloud.height);
  f.points.xyz.resize(3 * cloud.size());
  f.points.rgb.resize(3 * cloud.size());
  f.truth.assign(cloud.size(), 0);
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    const auto& p = cloud[i];
    f.points.xyz[3 * i] = p.x;
    f.points.xyz[3 * i + 1] = p.y;
    f.points.xyz[3 * i + 2] = p.z;
    f.points.rgb[3 * i] = p.r;
    f.points.rgb[3 * i + 1] = p.g;
    f.points.rgb[3 * i + 2] = p.b;
    const bool finite =
        std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z);
    if (finite && p.label >= 20) f.truth[i] = static_cast<int>(p.label / 10);
  }
  return f;
}

// A distinct colour per index (golden-angle hues).
std::array<uint8_t, 3> Palette(int k) {
  const double h = std::fmod(k * 137.508, 360.0) / 60.0;
  const double x = 1 - std::abs(std::fmod(h, 2.0) - 1);
  double r = 0, g = 0, b = 0;
  switch (static_cast<int>(h)) {
    case 0: r = 1; g = x; break;
    case 1: r = x; g = 1; break;
    case 2: g = 1; b = x; break;
    case 3: g = x; b = 1; break;
    case 4: r = x; b = 1; break;
    default: r = 1; b = x; break;
  }
  return {static_cast<uint8_t>(60 + 195 * r), static_cast<uint8_t>(60 + 195 * g),
          static_cast<uint8_t>(60 + 195 * b)};
}

// Ground truth (left) beside the segments (right): each object in its
// colour over the dimmed image; a segment takes the colour of the object
// it is the best match of, other segments are grey-striped.
Status WriteFramePicture(const std::string& path, const LabelledFrame& f,
                         const std::vector<std::vector<int>>& segments,
                         const FrameScore& score) {
  const int w = f.points.width, h = f.points.height;
  std::vector<uint8_t> img(static_cast<std::size_t>(2 * w) * h * 3);
  auto put = [&](int x, int y, std::array<uint8_t, 3> c) {
    uint8_t* px = &img[3 * (static_cast<std::size_t>(y) * 2 * w + x)];
    px[0] = c[0];
    px[1] = c[1];
    px[2] = c[2];
  };
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      const std::size_t i = static_cast<std::size_t>(y) * w + x;
      const uint8_t grey = static_cast<uint8_t>(
          (f.points.rgb[3 * i] + f.points.rgb[3 * i + 1] +
           f.points.rgb[3 * i + 2]) / 9);
      put(x, y, {grey, grey, grey});
      put(w + x, y, {grey, grey, grey});
      if (f.truth[i] > 0) put(x, y, Palette(f.truth[i]));
    }
  }
  std::vector<int> colour(segments.size(), -1);
  for (const ObjectScore& o : score.objects) {
    if (o.best_segment >= 0 && o.best_iou >= kCoveredIou) colour[o.best_segment] = o.id;
  }
  for (std::size_t s = 0; s < segments.size(); ++s) {
    for (int i : segments[s]) {
      const int x = i % w, y = i / w;
      if (colour[s] >= 0) {
        put(w + x, y, Palette(colour[s]));
      } else {
        const uint8_t v = ((x + y) / 4) % 2 ? 255 : 120;
        put(w + x, y, {v, v, v});
      }
    }
  }
  return WriteRgbPng(path, 2 * w, h, img);
}

struct MethodTally {
  std::string name;
  int frames = 0, objects = 0, covered = 0, over = 0, under = 0, segments = 0;
  double iou_sum = 0;
  std::vector<double> ms;
  json per_frame = json::array();
  void Add(const std::string& file, const FrameScore& s, double frame_ms) {
    ++frames;
    objects += static_cast<int>(s.objects.size());
    covered += s.covered();
    over += s.over();
    under += s.under();
    segments += s.segments;
    for (const ObjectScore& o : s.objects) iou_sum += o.best_iou;
    ms.push_back(frame_ms);
    json objs = json::array();
    for (const ObjectScore& o : s.objects) {
      objs.push_back({{"id", o.id}, {"points", o.points}, {"best_iou", o.best_iou},
                      {"over", o.over}, {"under", o.under}});
    }
    per_frame.push_back({{"file", file}, {"objects", objs},
                         {"segments", s.segments}, {"ms", frame_ms}});
  }
  double coverage() const { return objects ? double(covered) / objects : 0; }
  double mean_iou() const { return objects ? iou_sum / objects : 0; }
  double median_ms() const {
    if (ms.empty()) return 0;
    std::vector<double> v = ms;
    std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
    return v[v.size() / 2];
  }
  json Summary() const {
    return {{"method", name},       {"frames", frames},
            {"objects", objects},   {"covered", covered},
            {"coverage", coverage()}, {"mean_iou", mean_iou()},
            {"over_segmented", over}, {"under_segmented", under},
            {"segments", segments}, {"median_ms", median_ms()}};
  }
};

std::string Fixed(double v, int digits) {
  char b[32];
  std::snprintf(b, sizeof(b), "%.*f", digits, v);
  return b;
}

// Checks --test, --test-views and --check and creates the report folder;
// *files: the frames to score, *report: the report folder or empty. Prints
// the problem and returns kExitUsage.
int PrepareSegmentationEval(const EvalFlags& flags,
                            std::vector<fs::path>* files, fs::path* report) {
  if (flags.test_dir.empty()) {
    std::cerr << "mugshot: eval --segmentation: give --test DIR\n";
    return kExitUsage;
  }
  std::optional<std::regex> views;
  try {
    if (!flags.test_views.empty()) views.emplace(flags.test_views);
  } catch (const std::regex_error& e) {
    std::cerr << "mugshot: eval: --test-views: " << e.what() << "\n";
    return kExitUsage;
  }
  *files = FrameFiles(flags.test_dir, views ? &*views : nullptr);
  if (files->empty()) {
    std::cerr << "mugshot: eval: " << flags.test_dir
              << ": no .pcd frames (matching --test-views)\n";
    return kExitUsage;
  }
  for (const std::string& c : flags.checks) {
    const bool bar = c.rfind("coverage>=", 0) == 0 || c.rfind("miou>=", 0) == 0;
    if (c != "baseline" &&
        !(bar && ParseCheckBar(c.substr(c.find(">=") + 2)))) {
      std::cerr << "mugshot: eval: bad --check '" << c
                << "' (segmentation: coverage>=X, miou>=X with X in [0, 1], "
                   "baseline)\n";
      return kExitUsage;
    }
  }
  *report = flags.report_dir.empty() ? fs::path() : fs::path(flags.report_dir);
  if (!report->empty()) {
    std::error_code ec;
    fs::create_directories(*report / "frames", ec);
    if (ec) {
      std::cerr << "mugshot: eval: " << report->string() << ": " << ec.message() << "\n";
      return kExitUsage;
    }
  }
  return kExitOk;
}

// Segments one frame through the server and each PCL segmenter, scores
// them into *server and *pcl (kSegBaselines' order), draws the frame's
// picture into report/frames when report is not empty, and prints a line.
// kExitUsage for an unreadable frame, kExitServer when the server fails.
int SegmentFrame(const fs::path& file, const fs::path& report,
                 mc::Client* client, MethodTally* server,
                 std::vector<MethodTally>* pcl) {
  std::string error;
  auto frame = LoadLabelledFrame(file, &error);
  if (!frame) {
    std::cerr << "mugshot: eval: " << file.string() << ": " << error << "\n";
    return kExitUsage;
  }
  mc::PclAdapterOptions load;
  load.kind = mc::CloudKind::kScene;
  auto cloud = LoadCloudFile(file.string(), load);
  if (!cloud.ok()) {
    std::cerr << "mugshot: eval: " << file.string() << ": "
              << cloud.status().message() << "\n";
    return kExitUsage;
  }
  mc::ClassifyOptions o;
  o.include_indices = true;
  o.max_objects = kMaxObjects;
  o.stages = mc::Stages::kVfh;
  o.disable_unknown = true;
  auto r = client->Classify(*cloud, o);
  if (!r.ok()) {
    std::cerr << "mugshot: eval: " << file.string() << ": "
              << r.status().ToString() << "\n";
    if (r.status().code() == StatusCode::kFailedPrecondition) {
      std::cerr << "mugshot: eval: --segmentation classifies through the "
                   "server: add a view of any object first\n";
    }
    return kExitServer;
  }
  std::vector<std::vector<int>> segments;
  for (const mc::ObjectResult& obj : r->objects) {
    segments.emplace_back(obj.indices.begin(), obj.indices.end());
  }
  const FrameScore score = ScoreSegmentation(frame->truth, segments);
  const std::string name = file.filename().string();
  server->Add(name, score, r->timings.segmentation_ms);
  if (!report.empty()) {
    const std::string pic =
        (report / "frames" / (file.stem().string() + ".png")).string();
    Status st = WriteFramePicture(pic, *frame, segments, score);
    if (!st.ok()) std::cerr << "mugshot: eval: " << pic << ": " << st.message() << "\n";
  }
  std::string line = name + ": mugshotd " + std::to_string(score.covered()) +
                     "/" + std::to_string(score.objects.size()) + " IoU " +
                     Fixed(score.mean_iou(), 2);
  for (std::size_t b = 0; b < pcl->size(); ++b) {
    const auto t0 = std::chrono::steady_clock::now();
    const auto segs = SegmentWithPcl(kSegBaselines[b], frame->points);
    const double ms = std::chrono::duration<double, std::milli>(
                          std::chrono::steady_clock::now() - t0).count();
    const FrameScore s = ScoreSegmentation(frame->truth, segs);
    (*pcl)[b].Add(name, s, ms);
    line += "; " + std::to_string(s.covered()) + " IoU " + Fixed(s.mean_iou(), 2);
  }
  std::cerr << line << "\n";
  return kExitOk;
}

// report.md: the method table, then a row per frame of the server's.
std::string SegmentationMarkdown(const EvalFlags& flags, std::size_t frames,
                                 const std::vector<const MethodTally*>& all,
                                 const MethodTally& server) {
  std::ostringstream md;
  md << "# " << (flags.title.empty() ? "Segmentation" : flags.title) << "\n\n";
  md << frames << " labelled frames from `" << flags.test_dir << "`";
  if (!flags.test_views.empty()) md << " matching `" << flags.test_views << "`";
  md << ". Every ground-truth object is scored by its best overlap (IoU) "
        "with a returned segment; it is covered at IoU >= "
     << Fixed(kCoveredIou, 1)
     << ". Over-segmented: two or more segments each hold at least "
     << Fixed(100 * kPartShare, 0)
     << " % of it (and are mostly it); under-segmented: its best segment "
        "also holds that share of another object. Milliseconds: the "
        "server's segmentation stage, and the baselines' wall time in this "
        "process.\n\n";
  md << "| method | objects covered | mean IoU | over-segmented | "
        "under-segmented | segments | median ms |\n|---|---|---|---|---|---|---|\n";
  for (const MethodTally* t : all) {
    md << "| " << t->name << " | " << t->covered << " / " << t->objects << " ("
       << Fixed(100 * t->coverage(), 1) << " %) | " << Fixed(t->mean_iou(), 3)
       << " | " << t->over << " | " << t->under << " | " << t->segments
       << " | " << Fixed(t->median_ms(), 1) << " |\n";
  }
  md << "\n## Frames (mugshotd)\n\n| frame | objects | covered | mean IoU | "
        "over | under | picture |\n|---|---|---|---|---|---|---|\n";
  for (const json& f : server.per_frame) {
    int n = 0, cov = 0, ov = 0, un = 0;
    double iou = 0;
    for (const json& o : f["objects"]) {
      ++n;
      const double b = o["best_iou"].get<double>();
      iou += b;
      cov += b >= kCoveredIou;
      ov += o["over"].get<bool>();
      un += o["under"].get<bool>();
    }
    const std::string file = f["file"].get<std::string>();
    md << "| " << file << " | " << n << " | " << cov << " | "
       << Fixed(n ? iou / n : 0, 3) << " | " << ov << " | " << un
       << " | [png](frames/" << fs::path(file).stem().string() << ".png) |\n";
  }
  return md.str();
}

// Judges each --check (already parsed by PrepareSegmentationEval) against
// the server's tally and the best PCL segmenter (nullptr: none ran), prints
// the verdicts and sets *failed when one is missed.
json JudgeSegmentationChecks(const EvalFlags& flags, const MethodTally& server,
                             const MethodTally* best, bool* failed) {
  json checks = json::array();
  for (const std::string& c : flags.checks) {
    bool ok = false;
    std::string detail;
    if (c == "baseline") {
      ok = !best || (server.coverage() >= best->coverage() &&
                     server.mean_iou() >= best->mean_iou());
      detail = best ? "best PCL: " + best->name + " " +
                          Fixed(best->coverage(), 3) + " / " +
                          Fixed(best->mean_iou(), 3)
                    : "no baseline ran";
    } else {
      const bool cov = c.rfind("coverage>=", 0) == 0;
      const double bar = *ParseCheckBar(c.substr(c.find(">=") + 2));
      const double v = cov ? server.coverage() : server.mean_iou();
      ok = v >= bar;
      detail = Fixed(v, 4);
    }
    *failed = *failed || !ok;
    checks.push_back({{"check", c}, {"passed", ok}, {"detail", detail}});
    std::cerr << "check " << c << ": " << (ok ? "ok" : "FAILED") << " ("
              << detail << ")\n";
  }
  return checks;
}

}  // namespace

int RunSegmentationEval(const EvalFlags& flags) {
  std::vector<fs::path> files;
  fs::path report;
  if (const int rc = PrepareSegmentationEval(flags, &files, &report);
      rc != kExitOk) {
    return rc;
  }
  const bool baselines = flags.seg_baselines != "off";

  mc::ClientOptions copts = flags.client_options;
  copts.timeout = std::chrono::milliseconds(
      static_cast<int64_t>(flags.timeout_s * 1000));
  auto client = mc::Client::Create(flags.server, copts);

  MethodTally server;
  server.name = "mugshotd";
  std::vector<MethodTally> pcl;
  if (baselines) {
    for (SegBaseline b : kSegBaselines) {
      pcl.emplace_back();
      pcl.back().name = SegBaselineName(b);
    }
  }
  std::cerr << "eval: segmenting " << files.size() << " frames\n";
  for (const fs::path& file : files) {
    const int rc = SegmentFrame(file, report, client.get(), &server, &pcl);
    if (rc != kExitOk) return rc;
  }

  // --- Report
  std::vector<const MethodTally*> all{&server};
  for (const MethodTally& t : pcl) all.push_back(&t);
  const MethodTally* best = nullptr;
  for (const MethodTally& t : pcl) {
    if (!best || t.coverage() > best->coverage() ||
        (t.coverage() == best->coverage() && t.mean_iou() > best->mean_iou())) {
      best = &t;
    }
  }
  const std::string md_text =
      SegmentationMarkdown(flags, files.size(), all, server);
  bool failed = false;
  const json checks = JudgeSegmentationChecks(flags, server, best, &failed);
  json out;
  out["frames"] = files.size();
  out["server"] = server.Summary();
  out["server"]["per_frame"] = server.per_frame;
  out["baselines"] = json::array();
  for (const MethodTally& t : pcl) {
    json b = t.Summary();
    b["per_frame"] = t.per_frame;
    out["baselines"].push_back(b);
  }
  out["checks"] = checks;
  if (!report.empty()) {
    std::ofstream(report / "report.md") << md_text;
    std::ofstream(report / "report.json") << out.dump(2) << "\n";
  }
  std::cout << md_text.substr(0, md_text.find("\n## Frames"));
  return failed ? kExitCheck : kExitOk;
}

}  // namespace mugshot::cli
