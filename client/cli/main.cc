// mugshot - command-line client of mugshotd.
//
// Exit codes: 0 success; 1 the server failed or refused a request (including
// "not found" and "server down"); 2 usage error (bad flags, an unreadable or
// unparsable input file). Errors go to stderr as "mugshot: <what>: <reason>".
#include <signal.h>
#include <sys/ioctl.h>
#include <unistd.h>

#include <grpc/support/log.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <sstream>
#include <string>
#include <system_error>
#include <utility>
#include <vector>

#include "eval.h"
#include "image_io.h"
#include "seg_eval.h"
#include "input.h"
#include "synth.h"
#include "mugshot/client/client.h"

namespace {

namespace fs = std::filesystem;
namespace mc = mugshot::client;
using json = nlohmann::json;
using mugshot::Status;
using mugshot::StatusCode;
using mugshot::StatusOr;

constexpr int kExitOk = 0;
constexpr int kExitServer = 1;
constexpr int kExitUsage = 2;

constexpr const char* kFooter = R"(Inputs:
  FILE is a .pcd or .ply point cloud. An organized cloud (height > 1) is sent
  as a compressed RGB-D frame and read as a scene; an unorganized cloud is sent
  as a packed cluster and the server decides whether it is a scene or a single
  object (override with --kind). Extra PCD fields (normals, ...) are ignored.
  FILE may also be an object crop, <view>_crop.png beside <view>_depthcrop.png
  (16-bit, mm), <view>_maskcrop.png and <view>_loc.txt ("x0,y0", the crop's
  corner in the 640x480 frame), as the Washington RGB-D Object Dataset keeps
  its views (intrinsics: its Kinect's, f = 570.3, centre 320,240): the masked
  object is sent as a cluster, with the plane it stands on when the pixels
  around the mask show one, or with --kind scene the whole crop as a frame
  that the server segments.
  An RGB-D image pair is given with
    --depth-image D.png|D.tiff   16-bit depth counts (0 = no return)
    --color-image C.png|.tiff|.jpg  registered colour, same size (optional)
    --intrinsics fx,fy,cx,cy     pinhole intrinsics of the depth camera
    --depth-unit 0.001           metres per depth count (default: 1 mm)
  e.g. mugshot classify --depth-image d.tiff --color-image c.tiff \
         --intrinsics 525,525,320,240

bulk-upload DIR expects DIR/<object name>/<view>.pcd|.ply|_crop.png; other
files are ignored. Re-running it is safe: views the server already stores (same
content) are skipped and counted as such.

Security: --tls-ca CA.pem talks TLS to a mugshotd started with --tls-cert
(add --tls-cert/--tls-key when it requires client certificates, --tls-ca on
the server); --token-file FILE sends the token in FILE as
"authorization: Bearer <token>" (mugshotd --auth-token-file).

Environment: MUGSHOT_SERVER sets the default of --server; MUGSHOT_TOKEN is
the token when --token-file is not given.
Exit codes: 0 success, 1 server error (or server unreachable), 2 usage error
(bad flags, unreadable or unparsable input file).)";

struct Globals {
  std::string server = "localhost:50051";
  double timeout_s = 30.0;
  // PEM files as given; LoadSecurity replaces them with their contents.
  std::string tls_ca;
  std::string tls_cert;
  std::string tls_key;
  std::string token_file;
  std::string token;  // from token_file, else $MUGSHOT_TOKEN
};

// Flags shared by every command that reads clouds.
struct InputFlags {
  std::string depth_encoding = "rvl";
  std::string color_encoding = "jpeg";
  int jpeg_quality = 90;
  float quantum_m = 0.001f;
  float depth_unit_m = 0.001f;
  std::string kind = "auto";
  std::vector<std::string> depth_images;
  std::vector<std::string> color_images;
  std::string intrinsics;
};

void AddInputFlags(CLI::App* app, InputFlags* f, bool image_pairs) {
  app->add_option("--depth-encoding", f->depth_encoding,
                  "Depth codec on the wire: rvl|zstd (both lossless)")
      ->check(CLI::IsMember({"rvl", "zstd"}))
      ->capture_default_str();
  app->add_option("--color-encoding", f->color_encoding,
                  "Colour codec on the wire: jpeg|png|zstd|none")
      ->check(CLI::IsMember({"jpeg", "png", "zstd", "none"}))
      ->capture_default_str();
  app->add_option("--jpeg-quality", f->jpeg_quality, "JPEG quality, 1-100")
      ->check(CLI::Range(1, 100))
      ->capture_default_str();
  app->add_option("--quantum", f->quantum_m,
                  "Point quantum of packed clusters, metres")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app->add_option("--depth-unit", f->depth_unit_m,
                  "Metres per depth count, of --depth-image files and of the "
                  "depth sent for organized clouds")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app->add_option("--kind", f->kind,
                  "How the server reads the input: auto|scene|cluster")
      ->check(CLI::IsMember({"auto", "scene", "cluster"}))
      ->capture_default_str();
  if (!image_pairs) return;
  app->add_option("--depth-image", f->depth_images,
                  "RGB-D input: 16-bit depth PNG/TIFF (repeatable)");
  app->add_option("--color-image", f->color_images,
                  "RGB-D input: registered colour PNG/TIFF/JPEG, one per "
                  "--depth-image (optional)");
  app->add_option("--intrinsics", f->intrinsics,
                  "RGB-D input: fx,fy,cx,cy in pixels (required with "
                  "--depth-image)");
}

void PrintError(const std::string& what, const std::string& reason) {
  std::cerr << "mugshot: " << what << ": " << reason << "\n";
}

mc::PclAdapterOptions AdapterOptions(const InputFlags& f) {
  mc::PclAdapterOptions o;
  o.depth_encoding = *mc::ParseDepthEncoding(f.depth_encoding);
  o.color_encoding = *mc::ParseColorEncoding(f.color_encoding);
  o.jpeg_quality = f.jpeg_quality;
  o.quantum_m = f.quantum_m;
  o.depth_unit_m = f.depth_unit_m;
  o.kind = f.kind == "scene"     ? mc::CloudKind::kScene
           : f.kind == "cluster" ? mc::CloudKind::kCluster
                                 : mc::CloudKind::kAuto;
  return o;
}

// One input: a cloud file, or a depth (+ colour) image pair.
struct InputSpec {
  std::string name;  // what we print: the file, or the depth image
  std::string color;
  bool is_pair = false;
};

std::string ReadableError(const std::string& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) return "no such file";
  if (fs::is_directory(path, ec)) return "is a directory";
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (f == nullptr) return std::strerror(errno);
  std::fclose(f);
  return "";
}

// Checks the inputs exist, are readable and have a known type before any
// request is made, so a typo costs no partial upload. Prints the problem and
// returns false.
bool CollectInputs(const std::vector<std::string>& files, const InputFlags& f,
                   std::vector<InputSpec>* out,
                   mugshot::wire::Intrinsics* intrinsics) {
  for (const std::string& file : files) {
    const std::string err = ReadableError(file);
    if (!err.empty()) {
      PrintError(file, err);
      return false;
    }
    if (!mugshot::cli::IsCloudFile(file)) {
      PrintError(file, "not a .pcd, .ply or <view>_crop.png file (use "
                       "--depth-image for RGB-D images)");
      return false;
    }
    out->push_back({file, "", false});
  }
  if (!f.depth_images.empty()) {
    if (f.intrinsics.empty()) {
      PrintError("--depth-image", "needs --intrinsics fx,fy,cx,cy");
      return false;
    }
    std::optional<mugshot::wire::Intrinsics> k =
        mugshot::cli::ParseIntrinsics(f.intrinsics);
    if (!k) {
      PrintError("--intrinsics", "expected fx,fy,cx,cy with fx, fy > 0, got '" +
                                     f.intrinsics + "'");
      return false;
    }
    *intrinsics = *k;
    if (!f.color_images.empty() &&
        f.color_images.size() != f.depth_images.size()) {
      PrintError("--color-image",
                 "give one per --depth-image (" +
                     std::to_string(f.depth_images.size()) + " depth, " +
                     std::to_string(f.color_images.size()) + " colour)");
      return false;
    }
    for (size_t i = 0; i < f.depth_images.size(); ++i) {
      std::string color = f.color_images.empty() ? "" : f.color_images[i];
      for (const std::string& path : {f.depth_images[i], color}) {
        if (path.empty()) continue;
        const std::string err = ReadableError(path);
        if (!err.empty()) {
          PrintError(path, err);
          return false;
        }
      }
      out->push_back({f.depth_images[i], color, true});
    }
  } else if (!f.color_images.empty() || !f.intrinsics.empty()) {
    PrintError("--color-image/--intrinsics", "need --depth-image");
    return false;
  }
  if (out->empty()) {
    PrintError("input", "no input: give FILE... or --depth-image");
    return false;
  }
  return true;
}

StatusOr<mc::CloudInput> LoadInput(const InputSpec& in,
                                   const mc::PclAdapterOptions& options,
                                   const mugshot::wire::Intrinsics& k) {
  if (in.is_pair) {
    return mugshot::cli::LoadRgbdPair(in.name, in.color, k, options);
  }
  StatusOr<mc::CloudInput> c = mugshot::cli::LoadCloudFile(in.name, options);
  if (!c.ok()) {
    return Status(c.status().code(), in.name + ": " + c.status().message());
  }
  return c;
}

std::chrono::milliseconds Timeout(const Globals& g, double factor = 1.0) {
  const double ms = std::max(1.0, g.timeout_s * 1000.0 * factor);
  return std::chrono::milliseconds(static_cast<int64_t>(std::llround(ms)));
}

mc::ClientOptions ClientOptionsOf(const Globals& g) {
  mc::ClientOptions o;
  o.timeout = Timeout(g);
  o.tls.root_ca = g.tls_ca;
  o.tls.client_cert = g.tls_cert;
  o.tls.client_key = g.tls_key;
  o.bearer_token = g.token;
  return o;
}

void PrintServerError(const Globals& g, const std::string& what,
                      const Status& s) {
  std::string reason = s.ToString();
  if (s.code() == StatusCode::kUnavailable) {
    reason += " (is mugshotd running at " + g.server + "?)";
  } else if (s.code() == StatusCode::kDeadlineExceeded) {
    char after[64];
    std::snprintf(after, sizeof(after), " (after %g s; see --timeout)",
                  g.timeout_s);
    reason += after;
  }
  PrintError(what, reason);
}

// The same failure as one JSON line on stdout, for --json scripts that
// read stdout only: {"error": "...", "code": "UNAVAILABLE"}.
void PrintJsonError(const std::string& what, const Status& s) {
  std::printf("%s\n", nlohmann::json{{"what", what},
                                      {"code", StatusCodeName(s.code())},
                                      {"error", s.message()}}
                          .dump()
                          .c_str());
}

// Shortest decimal that round-trips the float, so JSON shows 0.9, not
// 0.89999997615814209.
double J(float v) {
  if (!std::isfinite(v)) return 0.0;
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.7g", static_cast<double>(v));
  return std::strtod(buf, nullptr);
}

json Vec(const mc::Vec3& v) { return json::array({J(v.x), J(v.y), J(v.z)}); }

json GeometryJson(const mc::Geometry& g) {
  return {{"height_m", J(g.height_m)},
          {"major_m", J(g.major_m)},
          {"minor_m", J(g.minor_m)},
          {"plane_known", g.plane_known}};
}

std::string IsoTime(std::chrono::system_clock::time_point t) {
  const std::time_t tt = std::chrono::system_clock::to_time_t(t);
  std::tm tm{};
  gmtime_r(&tt, &tm);
  char buf[32];
  std::strftime(buf, sizeof(buf), "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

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
  json j = {{"label", o.label},
            {"confidence", J(o.confidence)},
            {"best_label", o.best_label},
            {"points", o.points},
            {"geometry", GeometryJson(o.geometry)},
            {"camera_box",
             {{"min", Vec(o.boxes.camera.min)},
              {"max", Vec(o.boxes.camera.max)}}},
            {"plane_box",
             {{"base_center", Vec(o.boxes.plane.base_center)},
              {"yaw_rad", J(o.boxes.plane.yaw_rad)},
              {"extents", Vec(o.boxes.plane.extents)}}},
            {"candidates", candidates}};
  if (!o.unknown_reason.empty()) j["unknown_reason"] = o.unknown_reason;
  return j;
}

// ------------------------------------------------------------- commands

int AddViewCommand(const Globals& g, const std::string& object,
                   const std::vector<std::string>& files,
                   const InputFlags& flags) {
  if (object.empty()) {
    PrintError("add-view", "--object must not be empty");
    return kExitUsage;
  }
  std::vector<InputSpec> specs;
  mugshot::wire::Intrinsics k;
  if (!CollectInputs(files, flags, &specs, &k)) return kExitUsage;
  const mc::PclAdapterOptions options = AdapterOptions(flags);
  // Read everything first: an unparsable file is a usage error and nothing
  // is uploaded.
  std::vector<mc::CloudInput> clouds;
  for (const InputSpec& s : specs) {
    StatusOr<mc::CloudInput> c = LoadInput(s, options, k);
    if (!c.ok()) {
      PrintError("add-view", c.status().message());
      return kExitUsage;
    }
    clouds.push_back(std::move(*c));
  }
  auto client = mc::Client::Create(g.server, ClientOptionsOf(g));
  int rc = kExitOk;
  for (size_t i = 0; i < specs.size(); ++i) {
    StatusOr<mc::AddViewResult> r = client->AddView(
        object, clouds[i],
        {{"file", fs::path(specs[i].name).filename().string()}});
    if (!r.ok()) {
      PrintServerError(g, specs[i].name, r.status());
      rc = kExitServer;
      if (r.status().code() == StatusCode::kUnavailable) break;
      continue;
    }
    std::printf("%s: view %lld of '%s' %s\n", specs[i].name.c_str(),
                static_cast<long long>(r->view_id), object.c_str(),
                r->created ? "created" : "already stored (skipped)");
  }
  return rc;
}

// Progress on stderr: a redrawn bar on a terminal, a line per 10% otherwise
// (logs stay readable).
class Progress {
 public:
  explicit Progress(size_t total) : total_(total), tty_(isatty(2) == 1) {}
  void Update(size_t done, uint64_t bytes) {
    if (total_ == 0) return;
    if (tty_) {
      winsize ws{};
      int cols = ioctl(2, TIOCGWINSZ, &ws) == 0 && ws.ws_col > 0 ? ws.ws_col
                                                                  : 80;
      const int width = std::max(10, std::min(50, cols - 40));
      const int fill = static_cast<int>(width * done / total_);
      std::fprintf(stderr, "\r[%s%s] %zu/%zu views %.1f MB",
                   std::string(fill, '#').c_str(),
                   std::string(width - fill, '.').c_str(), done, total_,
                   bytes / 1e6);
      if (done == total_) std::fprintf(stderr, "\n");
      std::fflush(stderr);
      return;
    }
    const size_t decile = 10 * done / total_;
    if (decile > last_decile_ || done == total_) {
      last_decile_ = decile;
      std::fprintf(stderr, "bulk-upload: %zu/%zu views sent (%.1f MB)\n", done,
                   total_, bytes / 1e6);
    }
  }
  // Ends the bar's line before another message is printed below it.
  void Break() {
    if (tty_) std::fprintf(stderr, "\n");
  }

 private:
  size_t total_;
  bool tty_;
  size_t last_decile_ = 0;
};

struct ViewFile {
  std::string object;
  std::string path;
};

// Set by the first SIGINT during bulk-upload: the stream then ends after
// the view being sent, the server commits what it received, and the counts
// so far are printed. The handler resets itself, so a second SIGINT stops
// the CLI at once.
volatile std::sig_atomic_t g_interrupted = 0;
extern "C" void OnBulkInterrupt(int) { g_interrupted = 1; }

class InterruptScope {
 public:
  InterruptScope() {
    struct sigaction sa {};
    sa.sa_handler = OnBulkInterrupt;
    sigemptyset(&sa.sa_mask);
    sa.sa_flags = SA_RESETHAND;
    sigaction(SIGINT, &sa, &old_);
  }
  ~InterruptScope() { sigaction(SIGINT, &old_, nullptr); }
  InterruptScope(const InterruptScope&) = delete;
  InterruptScope& operator=(const InterruptScope&) = delete;

 private:
  struct sigaction old_ {};
};

constexpr int kExitInterrupted = 130;  // 128 + SIGINT, as shells report it

int BulkUploadCommand(const Globals& g, const std::string& dir,
                      const InputFlags& flags, bool as_json) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) {
    PrintError(dir, fs::exists(dir, ec) ? "not a directory" : "no such directory");
    return kExitUsage;
  }
  std::vector<ViewFile> views;
  size_t ignored = 0;
  std::vector<fs::path> objects;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    const std::string name = e.path().filename().string();
    if (name.empty() || name[0] == '.') continue;
    if (e.is_directory(ec)) {
      objects.push_back(e.path());
    } else {
      ++ignored;
    }
  }
  if (ec) {
    PrintError(dir, ec.message());
    return kExitUsage;
  }
  std::sort(objects.begin(), objects.end());
  for (const fs::path& obj : objects) {
    std::vector<std::string> files;
    for (const auto& e : fs::directory_iterator(obj, ec)) {
      const std::string name = e.path().filename().string();
      if (name.empty() || name[0] == '.') continue;
      if (e.is_regular_file(ec) && mugshot::cli::IsCloudFile(name)) {
        files.push_back(e.path().string());
      } else {
        ++ignored;
      }
    }
    std::sort(files.begin(), files.end());
    for (std::string& f : files) {
      views.push_back({obj.filename().string(), std::move(f)});
    }
  }
  if (views.empty()) {
    PrintError(dir, "no views found: expected DIR/<object>/<view>.pcd|.ply");
    return kExitUsage;
  }

  const mc::PclAdapterOptions options = AdapterOptions(flags);
  auto client = mc::Client::Create(g.server, ClientOptionsOf(g));
  std::vector<const ViewFile*> sent;  // stream position -> file
  size_t next = 0;
  size_t unreadable = 0;
  // Files that parse but hold no points (PCL's *_vfh.pcd descriptor files
  // beside the clusters): skipped with a note, not failed.
  std::vector<std::string> not_clouds;
  auto report = [&](const std::string& file, const std::string& error,
                    const char* kind) {
    if (as_json) {
      std::printf("%s\n",
                  json{{"file", file}, {kind, error}}.dump().c_str());
    } else if (std::string(kind) == "error") {
      PrintError(file, error);
    }
  };
  Progress progress(views.size());
  size_t attempted = 0;
  uint64_t bytes = 0;
  // --timeout is per view: the whole stream gets timeout x views.
  mc::CallOptions call;
  call.timeout = Timeout(g, static_cast<double>(views.size()));
  const InterruptScope interrupt_scope;
  StatusOr<mc::BulkResult> r = client->AddViews(
      [&](mc::ViewUpload* out) {
        while (next < views.size() && !g_interrupted) {
          const ViewFile& v = views[next++];
          StatusOr<mc::CloudInput> c =
              mugshot::cli::LoadCloudFile(v.path, options);
          if (!c.ok()) {
            ++attempted;
            if (c.status().code() == StatusCode::kFailedPrecondition) {
              not_clouds.push_back(v.path);
              report(v.path, c.status().message(), "skipped");
            } else {
              ++unreadable;
              progress.Break();
              report(v.path, c.status().message(), "error");
            }
            progress.Update(attempted, bytes);
            continue;
          }
          out->object = v.object;
          out->cloud = std::move(*c);
          out->metadata = {{"file", fs::path(v.path).filename().string()}};
          sent.push_back(&v);
          return true;
        }
        return false;
      },
      [&](const mc::BulkProgress& p) {
        ++attempted;
        bytes = p.bytes_sent;
        progress.Update(attempted, bytes);
      },
      call);
  if (!r.ok()) {
    // The stream's summary never came: the server committed a prefix of
    // what was sent, and a re-run skips what it stored.
    progress.Break();
    PrintServerError(g, "bulk-upload " + dir, r.status());
    if (as_json) {
      std::printf("%s\n",
                  json{{"error", r.status().ToString()},
                       {"views", views.size()},
                       {"sent", sent.size()},
                       {"unreadable", unreadable},
                       {"not_clouds", not_clouds.size()},
                       {"not_sent", views.size() - attempted}}
                      .dump()
                      .c_str());
    }
    std::fprintf(stderr,
                 "bulk-upload: stopped after sending %zu of %zu views (%zu "
                 "unreadable, %zu not point clouds, %zu not yet read); the "
                 "server stored at most the views sent. Re-run the same "
                 "command: views already stored are skipped.\n",
                 sent.size(), views.size(), unreadable, not_clouds.size(),
                 views.size() - attempted);
    return kExitServer;
  }
  for (const std::string& e : r->errors) {
    // "view N: reason" -> name the file.
    std::string what = "bulk-upload";
    unsigned long idx = 0;
    if (std::sscanf(e.c_str(), "view %lu:", &idx) == 1 && idx < sent.size()) {
      what = sent[idx]->path;
    }
    report(what, e, "error");
  }
  const bool interrupted = g_interrupted != 0;
  if (interrupted) {
    progress.Break();
    std::fprintf(stderr,
                 "bulk-upload: interrupted: %zu of %zu files read, %zu views "
                 "sent and committed as counted below; re-run the same "
                 "command to send the rest (stored views are skipped)\n",
                 attempted, views.size(), sent.size());
  }
  const size_t uploaded = views.size() - not_clouds.size();
  if (as_json) {
    std::printf("%s\n", json{{"views", uploaded},
                             {"interrupted", interrupted},
                             {"objects", objects.size()},
                             {"created", r->created},
                             {"duplicates", r->duplicates},
                             {"failed", r->failed + unreadable},
                             {"unreadable", unreadable},
                             {"not_clouds", not_clouds.size()},
                             {"ignored", ignored}}
                            .dump()
                            .c_str());
  } else {
    std::printf(
        "bulk-upload: %zu views in %zu objects: %u created, %u skipped "
        "(already stored), %u failed",
        uploaded, objects.size(), r->created, r->duplicates,
        r->failed + static_cast<uint32_t>(unreadable));
    if (unreadable > 0) std::printf(" (%zu unreadable)", unreadable);
    if (!not_clouds.empty()) {
      std::printf("; %zu files skipped that hold no points (e.g. %s)",
                  not_clouds.size(),
                  fs::path(not_clouds.front()).filename().string().c_str());
    }
    if (ignored > 0) std::printf("; %zu other files ignored", ignored);
    std::printf("\n");
  }
  if (r->failed > 0) return kExitServer;
  if (interrupted) return kExitInterrupted;
  if (unreadable > 0) return kExitUsage;
  return kExitOk;
}

struct ClassifyFlags {
  std::string metric;
  std::string stages;
  uint32_t k = 0;
  uint32_t max_objects = 0;
  bool json = false;
  bool disable_unknown = false;
  float min_confidence = 0.0f;
  // Each object's input point indices in the --json output.
  bool indices = false;
  // Folder for <input>_labels.png: 16-bit, the object's number (1 = the
  // first listed) per pixel, 0 = none. RGB-D frames only.
  std::string label_dir;
};

void PrintClassifyTable(const std::string& file, const mc::ClassifyResult& r) {
  std::printf("%s: %zu object%s%s, %.1f ms\n", file.c_str(), r.objects.size(),
              r.objects.size() == 1 ? "" : "s",
              r.plane ? " on a plane" : "", r.timings.total_ms);
  if (r.objects.empty()) return;
  std::printf("  %-3s %-20s %6s %-20s %7s %8s %8s %8s\n", "#", "label", "conf",
              "best match", "points", "height", "major", "minor");
  for (size_t i = 0; i < r.objects.size(); ++i) {
    const mc::ObjectResult& o = r.objects[i];
    std::printf("  %-3zu %-20s %6.2f %-20s %7u %6.1fmm %6.1fmm %6.1fmm\n",
                i + 1, o.label.c_str(), o.confidence, o.best_label.c_str(),
                o.points, 1000 * o.geometry.height_m,
                1000 * o.geometry.major_m, 1000 * o.geometry.minor_m);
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
        std::printf("%s\n", json{{"file", s.name}, {"error", c.status().message()}}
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
            (fs::path(cf.label_dir) / (fs::path(s.name).stem().string() + "_labels.png"))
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

int ListCommand(const Globals& g, bool as_json) {
  auto client = mc::Client::Create(g.server, ClientOptionsOf(g));
  StatusOr<std::vector<mc::ObjectInfo>> r = client->ListObjects();
  if (!r.ok()) {
    PrintServerError(g, "list", r.status());
    if (as_json) PrintJsonError("list", r.status());
    return kExitServer;
  }
  if (as_json) {
    json objects = json::array();
    for (const mc::ObjectInfo& o : *r) {
      objects.push_back({{"name", o.name},
                         {"view_count", o.view_count},
                         {"mean_geometry", GeometryJson(o.mean_geometry)},
                         {"min_geometry", GeometryJson(o.min_geometry)},
                         {"max_geometry", GeometryJson(o.max_geometry)},
                         {"created", IsoTime(o.created)}});
    }
    std::printf("%s\n", json{{"objects", objects}}.dump().c_str());
    return kExitOk;
  }
  if (r->empty()) {
    std::printf("no objects\n");
    return kExitOk;
  }
  std::printf("%-24s %6s %9s %9s %9s  %s\n", "object", "views", "height",
              "major", "minor", "created (UTC)");
  uint64_t views = 0;
  for (const mc::ObjectInfo& o : *r) {
    std::printf("%-24s %6u %7.1fmm %7.1fmm %7.1fmm  %s\n", o.name.c_str(),
                o.view_count, 1000 * o.mean_geometry.height_m,
                1000 * o.mean_geometry.major_m, 1000 * o.mean_geometry.minor_m,
                IsoTime(o.created).c_str());
    views += o.view_count;
  }
  std::printf("%zu objects, %llu views (mean geometry)\n", r->size(),
              static_cast<unsigned long long>(views));
  return kExitOk;
}

int DeleteCommand(const Globals& g, const std::string& name) {
  auto client = mc::Client::Create(g.server, ClientOptionsOf(g));
  StatusOr<uint32_t> r = client->DeleteObject(name);
  if (!r.ok()) {
    PrintServerError(g, "delete " + name, r.status());
    return kExitServer;
  }
  std::printf("deleted '%s' (%u views)\n", name.c_str(), *r);
  return kExitOk;
}

int DeleteViewCommand(const Globals& g, int64_t id) {
  auto client = mc::Client::Create(g.server, ClientOptionsOf(g));
  Status s = client->DeleteView(id);
  if (!s.ok()) {
    PrintServerError(g, "delete-view " + std::to_string(id), s);
    return kExitServer;
  }
  std::printf("deleted view %lld\n", static_cast<long long>(id));
  return kExitOk;
}

int InfoCommand(const Globals& g, bool as_json) {
  auto client = mc::Client::Create(g.server, ClientOptionsOf(g));
  StatusOr<mc::Info> r = client->GetInfo();
  if (!r.ok()) {
    PrintServerError(g, "info", r.status());
    if (as_json) PrintJsonError("info", r.status());
    return kExitServer;
  }
  const mc::Info& i = *r;
  if (as_json) {
    json settings = json::parse(i.descriptor_settings, nullptr, false);
    if (settings.is_discarded()) settings = i.descriptor_settings;
    json out{{"server", g.server},
             {"version", i.version},
             {"descriptor_settings", settings},
             {"metrics", i.metrics},
             {"stages", i.stages},
             {"object_count", i.object_count},
             {"view_count", i.view_count},
             {"database_bytes", i.database_bytes},
             {"database_path", i.database_path},
             {"max_message_bytes", i.max_message_bytes},
             {"change_seq", i.change_seq}};
    if (i.replica) {
      out["replica"] = {{"writer", i.replica->writer},
                        {"connected", i.replica->connected},
                        {"applied_seq", i.replica->applied_seq},
                        {"writer_seq", i.replica->writer_seq},
                        {"lag_changes", i.replica->lag_changes},
                        {"last_contact_ms_ago", i.replica->last_contact_ms_ago},
                        {"last_error", i.replica->last_error}};
    }
    std::printf("%s\n", out.dump().c_str());
    return kExitOk;
  }
  auto join = [](const std::vector<std::string>& v) {
    std::string s;
    for (const std::string& x : v) s += (s.empty() ? "" : ", ") + x;
    return s;
  };
  std::printf("server:       %s\n", g.server.c_str());
  std::printf("version:      %s\n", i.version.c_str());
  std::printf("objects:      %u\n", i.object_count);
  std::printf("views:        %llu\n",
              static_cast<unsigned long long>(i.view_count));
  std::printf("database:     %s (%.1f MB)\n", i.database_path.c_str(),
              i.database_bytes / 1e6);
  std::printf("metrics:      %s\n", join(i.metrics).c_str());
  std::printf("stages:       %s\n", join(i.stages).c_str());
  std::printf("max message:  %llu bytes\n",
              static_cast<unsigned long long>(i.max_message_bytes));
  std::printf("descriptors:  %s\n", i.descriptor_settings.c_str());
  std::printf("change seq:   %llu\n",
              static_cast<unsigned long long>(i.change_seq));
  if (i.replica) {
    const mc::Info::Replica& r = *i.replica;
    std::printf("replica of:   %s (%s), applied seq %llu, writer seq %llu, "
                "lag %llu changes, last contact %llu ms ago\n",
                r.writer.c_str(), r.connected ? "connected" : "disconnected",
                static_cast<unsigned long long>(r.applied_seq),
                static_cast<unsigned long long>(r.writer_seq),
                static_cast<unsigned long long>(r.lag_changes),
                static_cast<unsigned long long>(r.last_contact_ms_ago));
    if (!r.last_error.empty()) {
      std::printf("replica error: %s\n", r.last_error.c_str());
    }
  }
  return kExitOk;
}

int HealthCommand(const Globals& g, const std::string& service) {
  auto client = mc::Client::Create(g.server, ClientOptionsOf(g));
  StatusOr<mc::HealthStatus> r = client->CheckHealth(service);
  if (!r.ok()) {
    PrintServerError(g, "health", r.status());
    return kExitServer;
  }
  std::printf("%s\n", mc::HealthStatusName(*r));
  return *r == mc::HealthStatus::kServing ? kExitOk : kExitServer;
}

// Reads the --tls-* files and the token before any request, so that a typo
// is a usage error rather than a failure on the first call. Prints the
// problem and returns false.
bool LoadSecurity(Globals* g) {
  if (g->tls_cert.empty() != g->tls_key.empty()) {
    PrintError("--tls-cert", "--tls-cert and --tls-key go together");
    return false;
  }
  for (auto [flag, value] : {std::pair{"--tls-ca", &g->tls_ca},
                             std::pair{"--tls-cert", &g->tls_cert},
                             std::pair{"--tls-key", &g->tls_key}}) {
    if (value->empty()) continue;
    std::ifstream in(*value, std::ios::binary);
    std::ostringstream text;
    if (in) text << in.rdbuf();
    if (!in || text.str().find("-----BEGIN") == std::string::npos) {
      const std::string err = ReadableError(*value);
      PrintError(flag, *value + ": " + (err.empty() ? "not a PEM file" : err));
      return false;
    }
    *value = text.str();
  }
  if (!g->token_file.empty()) {
    std::ifstream in(g->token_file, std::ios::binary);
    std::ostringstream text;
    if (in) text << in.rdbuf();
    if (!in) {
      PrintError("--token-file", g->token_file + ": " +
                                     ReadableError(g->token_file));
      return false;
    }
    g->token = text.str();
  } else if (const char* env = std::getenv("MUGSHOT_TOKEN")) {
    g->token = env;
  }
  // A trailing newline (echo ... > file) is not part of the token.
  const auto space = [](char c) {
    return c == ' ' || c == '\t' || c == '\r' || c == '\n';
  };
  while (!g->token.empty() && space(g->token.back())) g->token.pop_back();
  size_t start = 0;
  while (start < g->token.size() && space(g->token[start])) ++start;
  g->token.erase(0, start);
  if (!g->token_file.empty() && g->token.empty()) {
    PrintError("--token-file", g->token_file + ": empty");
    return false;
  }
  return true;
}

}  // namespace

// gRPC's own log lines (e.g. "E1221 ... ssl_transport_security.cc ...
// certificate verify failed") would reach the user before, and beside, the
// CLI's message about the same failure; the CLI reports every failure
// itself. GRPC_VERBOSITY or GRPC_TRACE in the environment keep them.
void QuietGrpcLog(gpr_log_func_args*) {}

int main(int argc, char** argv) {
  if (std::getenv("GRPC_VERBOSITY") == nullptr &&
      std::getenv("GRPC_TRACE") == nullptr) {
    gpr_set_log_function(QuietGrpcLog);
  }
  CLI::App app{
      "mugshot - client of the mugshotd 3D object recognition service"};
  app.footer(kFooter);
  app.require_subcommand(1);
  // Global flags may also follow the subcommand.
  app.fallthrough();

  Globals g;
  app.add_option("--server", g.server, "mugshotd address HOST:PORT")
      ->envname("MUGSHOT_SERVER")
      ->capture_default_str();
  app.add_option("--timeout", g.timeout_s,
                 "Deadline of each request in seconds (bulk-upload: per view)")
      ->check([](const std::string& a) -> std::string {
        char* end = nullptr;
        const double v = std::strtod(a.c_str(), &end);
        if (end == a.c_str() || *end != '\0' || !(v > 0.0 && v <= 86400.0)) {
          return "must be a number of seconds in (0, 86400], got " +
                 a.substr(0, 40);
        }
        return {};
      })
      ->capture_default_str();
  app.add_option("--tls-ca", g.tls_ca,
                 "Use TLS; PEM CA certificates that verify mugshotd");
  app.add_option("--tls-cert", g.tls_cert,
                 "Use TLS with this PEM client certificate (mutual TLS)");
  app.add_option("--tls-key", g.tls_key, "PEM private key of --tls-cert");
  app.add_option("--token-file", g.token_file,
                 "File holding the bearer token (default: $MUGSHOT_TOKEN)");

  // add-view
  InputFlags add_flags;
  std::string add_object;
  std::vector<std::string> add_files;
  CLI::App* add = app.add_subcommand("add-view", "Store training views of an object");
  add->add_option("--object", add_object, "Object name")->required();
  add->add_option("FILE", add_files, ".pcd/.ply views");
  AddInputFlags(add, &add_flags, true);

  // bulk-upload
  InputFlags bulk_flags;
  std::string bulk_dir;
  CLI::App* bulk = app.add_subcommand(
      "bulk-upload", "Upload DIR/<object>/<view files> over one stream");
  bulk->add_option("DIR", bulk_dir, "Folder of object folders")->required();
  bool bulk_json = false;
  bulk->add_flag("--json", bulk_json,
                 "One JSON line per failed or skipped file, then the summary");
  AddInputFlags(bulk, &bulk_flags, false);

  // classify
  InputFlags cls_flags;
  ClassifyFlags cf;
  std::vector<std::string> cls_files;
  CLI::App* cls = app.add_subcommand("classify", "Recognise the objects in clouds");
  cls->add_option("FILE", cls_files, ".pcd/.ply scenes or clusters");
  cls->add_option("--metric", cf.metric, "VFH histogram distance")
      ->check(CLI::IsMember({"l1", "l2", "bhattacharyya", "kl", "chi2", "hik"}));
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
  AddInputFlags(cls, &cls_flags, true);

  // list
  bool list_json = false;
  CLI::App* list = app.add_subcommand("list", "List the stored objects");
  list->add_flag("--json", list_json, "Print one JSON document");

  // delete
  std::string del_name;
  CLI::App* del = app.add_subcommand("delete", "Delete an object and its views");
  del->add_option("NAME", del_name, "Object name")->required();

  // delete-view
  int64_t del_view = 0;
  CLI::App* delv = app.add_subcommand("delete-view", "Delete one view by id");
  delv->add_option("ID", del_view, "View id")->required();

  // info
  bool info_json = false;
  CLI::App* info = app.add_subcommand("info", "Show server and database info");
  info->add_flag("--json", info_json, "Print one JSON document");

  // health
  std::string health_service;
  CLI::App* health = app.add_subcommand("health", "grpc.health.v1 check (exit 0 if SERVING)");
  health->add_option("--service", health_service, "Service name ('' = server)");

  // synth (local, no server)
  mugshot::cli::SynthFlags sf;
  CLI::App* synth = app.add_subcommand(
      "synth", "Write a synthetic RGB-D dataset with the virtual sensor");
  synth->add_option("--objects", sf.objects,
                    "'paper' (the seven paper objects), object names "
                    "(mug_tiny, ..., box, bottle, bowl) or .ply/.obj meshes")
      ->delimiter(',')
      ->capture_default_str();
  synth->add_option("--views", sf.views, "Views per object (or scenes)")
      ->check(CLI::Range(1, 100000))
      ->capture_default_str();
  synth->add_option("--seed", sf.seed, "Seed; same seed, same files")
      ->capture_default_str();
  synth->add_option("--objects-per-scene", sf.objects_per_scene,
                    "1 = single-object views; 2-4 = multi-object scenes")
      ->check(CLI::Range(1, 4))
      ->capture_default_str();
  synth->add_flag("--vary-objects-per-scene", sf.vary_objects_per_scene,
                  "Draw 1..objects-per-scene objects per scene");
  synth->add_option("--scenes", sf.scenes,
                    "Multi-object scenes to write (0 = --views)");
  synth->add_option("--views-per-scene", sf.views_per_scene,
                    "Viewpoints per multi-object scene")
      ->check(CLI::Range(1, 1000));
  synth->add_option("--distractors", sf.distractors,
                    "Distractor objects (not in the database) per scene")
      ->check(CLI::Range(0, 3));
  synth->add_flag("--no-wall", sf.no_wall, "No wall behind the table");
  synth->add_flag("--no-clutter", sf.no_clutter, "No clutter on the floor");
  synth->add_flag("--uncompressed", sf.uncompressed,
                  "Write binary PCDs (~4.9 MB/frame) instead of LZF");
  synth->add_option("--sensor", sf.sensor,
                    "Sensor model: kinect (Kinect v1 VGA), ideal, noisy, qvga "
                    "(320x240), d435 (848x480 active stereo)")
      ->capture_default_str();
  synth->add_option("--camera-distance", sf.camera_distance_m,
                    "MIN,MAX camera distance from the table centre in metres "
                    "(default 0.6,1.4)")
      ->delimiter(',')
      ->expected(2);
  synth->add_flag("--overwrite", sf.overwrite,
                  "Replace an existing dataset in OUT");
  synth->add_option("OUT", sf.out, "Output folder")->required();

  // eval
  mugshot::cli::EvalFlags ef;
  CLI::App* eval = app.add_subcommand(
      "eval", "Train the server on one dataset, classify another, report "
              "confusion matrices and accuracy per metric");
  eval->add_option("--train", ef.train_dir,
                   "Training dataset (synth folder or DIR/<object>/<views>)");
  eval->add_option("--test", ef.test_dir, "Test dataset")->required();
  eval->add_flag("--leave-one-out", ef.leave_one_out,
                 "Leave-one-view-out on the --test folder alone");
  eval->add_option("--holdout", ef.holdout,
                   "Object never uploaded; 'unknown' is the right answer")
      ->delimiter(',');
  eval->add_option("--metrics", ef.metrics, "Metrics to sweep, or 'all'")
      ->delimiter(',')
      ->capture_default_str();
  eval->add_option("--stages", ef.stages, "Stage settings to sweep, or 'all'")
      ->delimiter(',')
      ->capture_default_str();
  eval->add_option("--matrix-metric", ef.matrix_metric,
                   "Metric of the confusion matrices")
      ->capture_default_str();
  eval->add_option("--unknown", ef.unknown,
                   "Unknown rejection: auto (on with --holdout), on, off")
      ->check(CLI::IsMember({"auto", "on", "off"}))
      ->capture_default_str();
  eval->add_option("--report", ef.report_dir,
                   "Write report.md, report.json and SVG heatmaps here");
  eval->add_flag("--reset", ef.reset,
                 "Delete every object on the server before training");
  eval->add_option("--title", ef.title, "Report title");
  eval->add_option("--check", ef.checks,
                   "Bar to enforce (exit 3 if missed): 'STAGES>=X', "
                   "'mean:STAGES>=X', 'unknown>=X', 'known>=X', 'order', "
                   "'baseline' (vfh+geometry+color beats PCL's tutorial "
                   "method, when the data has PCL's *_vfh.pcd)");
  eval->add_option("--max-samples", ef.max_samples,
                   "Classify at most this many test samples (0 = all)");
  eval->add_option("--train-views", ef.train_views,
                   "Train only on view files whose name matches this "
                   "regular expression (ECMAScript, searched), e.g. "
                   "'_1_[0-9]+_crop' for one wrgbd sequence");
  eval->add_option("--test-views", ef.test_views,
                   "Classify only view files whose name matches this "
                   "regular expression");
  eval->add_option("--kind", ef.kind,
                   "How the server reads each view: auto|scene|cluster "
                   "(object crops: cluster = the masked object, scene = the "
                   "whole crop)")
      ->check(CLI::IsMember({"auto", "scene", "cluster"}))
      ->capture_default_str();
  eval->add_flag("--segmentation", ef.segmentation,
                 "Score the server's scene segmentation on labelled .pcd "
                 "frames under --test (a per-point 'label' field, as the "
                 "Object Segmentation Database's): coverage at IoU >= 0.5, "
                 "mean IoU, over-/under-segmentation, a PNG per frame");
  eval->add_option("--seg-baselines", ef.seg_baselines,
                   "With --segmentation: also run PCL's segmenters on the "
                   "same frames (on|off)")
      ->check(CLI::IsMember({"on", "off"}))
      ->capture_default_str();

  // CLI11 reports an unknown command as "a subcommand is required"; name it.
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--server" || a == "--timeout" || a == "--tls-ca" ||
        a == "--tls-cert" || a == "--tls-key" || a == "--token-file") {
      ++i;  // its value
      continue;
    }
    if (a.empty() || a[0] == '-') continue;
    bool known = false;
    for (const CLI::App* sub :
         app.get_subcommands([](CLI::App*) { return true; })) {
      known = known || sub->check_name(a);
    }
    if (!known) {
      PrintError(a, "unknown command (see mugshot --help)");
      return kExitUsage;
    }
    break;
  }

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int rc = app.exit(e);  // prints help or the error
    return rc == 0 ? kExitOk : kExitUsage;
  }

  if (!LoadSecurity(&g)) return kExitUsage;

  if (add->parsed()) return AddViewCommand(g, add_object, add_files, add_flags);
  if (bulk->parsed()) {
    return BulkUploadCommand(g, bulk_dir, bulk_flags, bulk_json);
  }
  if (cls->parsed()) return ClassifyCommand(g, cls_files, cls_flags, cf);
  if (list->parsed()) return ListCommand(g, list_json);
  if (del->parsed()) return DeleteCommand(g, del_name);
  if (delv->parsed()) return DeleteViewCommand(g, del_view);
  if (info->parsed()) return InfoCommand(g, info_json);
  if (health->parsed()) return HealthCommand(g, health_service);
  if (synth->parsed()) return mugshot::cli::RunSynth(sf);
  if (eval->parsed()) {
    ef.server = g.server;
    ef.timeout_s = g.timeout_s;
    ef.client_options = ClientOptionsOf(g);
    return ef.segmentation ? mugshot::cli::RunSegmentationEval(ef)
                           : mugshot::cli::RunEval(ef);
  }
  return kExitUsage;
}
