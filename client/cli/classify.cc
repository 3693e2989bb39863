// `mugshot classify`: recognises the objects in clouds, object crops and
// RGB-D image pairs, printed as a table or one JSON line per input, with
// optional per-object point indices and a label image per RGB-D frame.
#include <CLI/CLI.hpp>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <system_error>
#include <variant>
#include <vector>

#include "command.h"
#include "image_io.h"
#include "input_flags.h"
#include "json_output.h"
#include "mugshot/client/client.h"

namespace mugshot::cli {
namespace {

namespace fs = std::filesystem;
namespace mc = mugshot::client;
using json = nlohmann::json;
using internal::AdapterOptions;
using internal::ClientOptionsOf;
using internal::CollectInputs;
using internal::GeometryJson;
using internal::InputFlags;
using internal::InputSpec;
using internal::J;
using internal::LoadInput;
using internal::PrintError;
using internal::PrintServerError;

// [x, y, z] in metres, each as J.
json Vec(const mc::Vec3& v) { return json::array({J(v.x), J(v.y), J(v.z)}); }

// One recognised object of a --json line: its label, geometry, boxes and
// candidates ("unknown_reason" only when it has one).
json ObjectJson(const mc::ObjectResult& o) {
  json candidates = json::array();
  for (const mc::Candidate& c : o.candidates) {
    candidates.push_back({{"view_id", c.view_id},
                          {"object", c.object},
                          {"vfh_distance", J(c.vfh_distance)},
                          {"height_diff_mm", J(c.height_diff_mm)},
                          {"major_diff_mm", J(c.major_diff_mm)},
                          {"minor_diff_mm", J(c.minor_diff_mm)},
                          {"geometry_distance", J(c.geometry_distance)},
                          {"color_distance", J(c.color_distance)},
                          {"score", J(c.score)}});
  }
  json j = {
      {"label", o.label},
      {"confidence", J(o.confidence)},
      {"best_label", o.best_label},
      {"points", o.points},
      {"geometry", GeometryJson(o.geometry)},
      {"camera_box",
       {{"min", Vec(o.boxes.camera.min)}, {"max", Vec(o.boxes.camera.max)}}},
      {"plane_box",
       {{"base_center", Vec(o.boxes.plane.base_center)},
        {"yaw_rad", J(o.boxes.plane.yaw_rad)},
        {"extents", Vec(o.boxes.plane.extents)}}},
      {"candidates", candidates}};
  if (!o.unknown_reason.empty()) j["unknown_reason"] = o.unknown_reason;
  return j;
}

// The flags of classify, as CLI11 parses them. CLI11 checks metric and
// stages against the names ParseMetric and ParseStages accept.
struct ClassifyFlags {
  std::vector<std::string> files;  // FILE..., scenes or clusters
  InputFlags input;                // --depth-image, --kind, codecs, ...
  std::string metric;              // --metric; "" = the server's default
  std::string stages;              // --stages; "" = the server's default
  uint32_t k = 0;                  // --k VFH candidates; 0 = server default
  uint32_t max_objects = 0;        // --max-objects; 0 = server default
  bool json = false;               // --json: one JSON line per input
  bool disable_unknown = false;    // --disable-unknown: never 'unknown'
  float min_confidence = 0.0f;     // --min-confidence, 0-1
  // Each object's input point indices in the --json output.
  bool indices = false;
  // Folder for <input>_labels.png: 16-bit, the object's number (1 = the
  // first listed) per pixel, 0 = none. RGB-D frames only.
  std::string label_dir;
};

// The table classify prints without --json: one row per object.
void PrintClassifyTable(const std::string& file, const mc::ClassifyResult& r) {
  std::printf("%s: %zu object%s%s, %.1f ms\n", file.c_str(), r.objects.size(),
              r.objects.size() == 1 ? "" : "s", r.plane ? " on a plane" : "",
              r.timings.total_ms);
  if (r.objects.empty()) return;
  std::printf("  %-3s %-20s %6s %-20s %7s %8s %8s %8s\n", "#", "label", "conf",
              "best match", "points", "height", "major", "minor");
  for (size_t i = 0; i < r.objects.size(); ++i) {
    const mc::ObjectResult& o = r.objects[i];
    std::printf("  %-3zu %-20s %6.2f %-20s %7u %6.1fmm %6.1fmm %6.1fmm\n",
                i + 1, o.label.c_str(), o.confidence, o.best_label.c_str(),
                o.points, 1000 * o.geometry.height_m, 1000 * o.geometry.major_m,
                1000 * o.geometry.minor_m);
    if (!o.unknown_reason.empty()) {
      std::printf("      (unknown: %s)\n", o.unknown_reason.c_str());
    }
  }
}

int ClassifyCommand(const Globals& g, const std::vector<std::string>& files,
                    const InputFlags& flags, const ClassifyFlags& cf) {
  mc::ClassifyOptions opts;
  if (!cf.metric.empty()) opts.metric = *mc::ParseMetric(cf.metric);
  if (!cf.stages.empty()) opts.stages = *mc::ParseStages(cf.stages);
  opts.k = cf.k;
  opts.max_objects = cf.max_objects;
  opts.disable_unknown = cf.disable_unknown;
  opts.min_confidence = cf.min_confidence;
  opts.include_indices = cf.indices || !cf.label_dir.empty();
  if (!cf.label_dir.empty()) {
    std::error_code ec;
    fs::create_directories(cf.label_dir, ec);
    if (ec) {
      PrintError(cf.label_dir, ec.message());
      return kExitUsage;
    }
  }

  std::vector<InputSpec> specs;
  mugshot::wire::Intrinsics k;
  if (!CollectInputs(files, flags, &specs, &k)) return kExitUsage;
  const mc::PclAdapterOptions options = AdapterOptions(flags);
  auto client = mc::Client::Create(g.server, ClientOptionsOf(g));
  bool usage_error = false, server_error = false;
  for (const InputSpec& s : specs) {
    StatusOr<mc::CloudInput> c = LoadInput(s, options, k);
    if (!c.ok()) {
      PrintError("classify", c.status().message());
      usage_error = true;
      if (cf.json) {
        std::printf("%s\n",
                    json{{"file", s.name}, {"error", c.status().message()}}
                        .dump()
                        .c_str());
      }
      continue;
    }
    StatusOr<mc::ClassifyResult> r = client->Classify(*c, opts);
    if (!r.ok()) {
      PrintServerError(g, s.name, r.status());
      server_error = true;
      if (cf.json) {
        std::printf("%s\n",
                    json{{"file", s.name}, {"error", r.status().ToString()}}
                        .dump()
                        .c_str());
      }
      // A down server fails every file the same way; say it once.
      if (r.status().code() == StatusCode::kUnavailable) break;
      continue;
    }
    if (!cf.label_dir.empty()) {
      const auto* frame = std::get_if<mc::RgbdInput>(&c->data);
      if (frame == nullptr) {
        PrintError(s.name, "--label-image needs an RGB-D frame, not a cluster");
        usage_error = true;
      } else {
        const std::string out =
            (fs::path(cf.label_dir) /
             (fs::path(s.name).stem().string() + "_labels.png"))
                .string();
        Status st = mugshot::cli::WriteLabelPng(out, frame->depth.width,
                                                frame->depth.height, *r);
        if (!st.ok()) {
          PrintError(out, st.message());
          usage_error = true;
        }
      }
    }
    if (cf.json) {
      json objects = json::array();
      for (const mc::ObjectResult& o : r->objects) {
        objects.push_back(ObjectJson(o));
        if (cf.indices) objects.back()["indices"] = o.indices;
      }
      json line = {{"file", s.name}, {"objects", objects}};
      if (r->plane) {
        const auto& p = *r->plane;
        line["plane"] = {J(p[0]), J(p[1]), J(p[2]), J(p[3])};
      }
      line["total_ms"] = r->timings.total_ms;
      std::printf("%s\n", line.dump().c_str());
    } else {
      PrintClassifyTable(s.name, *r);
    }
    std::fflush(stdout);
  }
  if (server_error) return kExitServer;
  return usage_error ? kExitUsage : kExitOk;
}

}  // namespace

Command MakeClassifyCommand(CLI::App* parent) {
  auto f = std::make_shared<ClassifyFlags>();
  ClassifyFlags& cf = *f;
  CLI::App* cls =
      parent->add_subcommand("classify", "Recognise the objects in clouds");
  cls->add_option("FILE", cf.files, ".pcd/.ply scenes or clusters");
  cls->add_option("--metric", cf.metric, "VFH histogram distance")
      ->check(
          CLI::IsMember({"l1", "l2", "bhattacharyya", "kl", "chi2", "hik"}));
  cls->add_option("--stages", cf.stages, "Classifier stages")
      ->check(CLI::IsMember({"vfh", "vfh+geometry", "vfh+geometry+color"}));
  cls->add_option("--k", cf.k, "VFH candidates (0 = server default)");
  cls->add_option("--max-objects", cf.max_objects,
                  "Most objects per scene (0 = server default)");
  cls->add_flag("--json", cf.json, "One JSON object per input per line");
  cls->add_flag("--disable-unknown", cf.disable_unknown,
                "Always report the best label, never 'unknown'");
  cls->add_option("--min-confidence", cf.min_confidence,
                  "Report 'unknown' for a label less sure than this (0-1)")
      ->check(CLI::Range(0.0f, 1.0f));
  cls->add_flag("--indices", cf.indices,
                "With --json: each object's input point indices "
                "(frames: v * width + u), to mask it in your own images");
  cls->add_option("--label-image", cf.label_dir,
                  "Write DIR/<input>_labels.png per RGB-D frame: 16-bit, "
                  "the object's number (1 = first listed) per pixel, 0 = none");
  internal::AddInputFlags(cls, &cf.input, true);
  return {cls, [f](const Globals& g) {
            return ClassifyCommand(g, f->files, f->input, *f);
          }};
}

}  // namespace mugshot::cli
