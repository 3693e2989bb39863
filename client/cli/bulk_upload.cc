// `mugshot bulk-upload DIR`: uploads DIR/<object>/<view files> over one
// stream, with a progress bar, a per-view deadline and a SIGINT that ends
// the stream cleanly. Re-running it skips the views the server stores.
#include <signal.h>
#include <sys/ioctl.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <csignal>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <system_error>
#include <utility>
#include <vector>

#include "command.h"
#include "input.h"
#include "input_flags.h"
#include "mugshot/client/client.h"

namespace mugshot::cli {
namespace {

namespace fs = std::filesystem;
namespace mc = mugshot::client;
using json = nlohmann::json;
using internal::AdapterOptions;
using internal::ClientOptionsOf;
using internal::InputFlags;
using internal::PrintError;
using internal::PrintServerError;
using internal::Timeout;

// The flags of bulk-upload, as CLI11 parses them.
struct BulkUploadFlags {
  std::string dir;    // DIR, required: the folder of object folders
  bool json = false;  // --json: a line per failed or skipped file, summary
  InputFlags input;   // --kind, codecs, ... (no image pairs)
};

// Progress on stderr: a redrawn bar on a terminal, a line per 10% otherwise
// (logs stay readable).
class Progress {
 public:
  explicit Progress(size_t total) : total_(total), tty_(isatty(2) == 1) {}
  void Update(size_t done, uint64_t bytes) {
    if (total_ == 0) return;
    if (tty_) {
      winsize ws{};
      int cols =
          ioctl(2, TIOCGWINSZ, &ws) == 0 && ws.ws_col > 0 ? ws.ws_col : 80;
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

// The view files of DIR/<object>/..., in object then file name order.
struct ViewListing {
  std::vector<ViewFile> views;    // the files to upload
  size_t ignored = 0;             // entries that are neither
  std::vector<fs::path> objects;  // the object folders, sorted
};

// Prints the problem and returns nullopt when DIR is not a readable folder
// or holds no view files.
std::optional<ViewListing> FindViews(const std::string& dir) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) {
    PrintError(dir,
               fs::exists(dir, ec) ? "not a directory" : "no such directory");
    return std::nullopt;
  }
  ViewListing listing;
  std::vector<ViewFile>& views = listing.views;
  size_t& ignored = listing.ignored;
  std::vector<fs::path>& objects = listing.objects;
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
    return std::nullopt;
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
    return std::nullopt;
  }
  return listing;
}

// The last line(s) of a stream that ended with the server's summary.
void PrintBulkSummary(bool as_json, const mc::BulkResult& r, size_t uploaded,
                      bool interrupted, size_t objects, size_t unreadable,
                      const std::vector<std::string>& not_clouds,
                      size_t ignored) {
  if (as_json) {
    std::printf("%s\n", json{{"views", uploaded},
                             {"interrupted", interrupted},
                             {"objects", objects},
                             {"created", r.created},
                             {"duplicates", r.duplicates},
                             {"failed", r.failed + unreadable},
                             {"unreadable", unreadable},
                             {"not_clouds", not_clouds.size()},
                             {"ignored", ignored}}
                            .dump()
                            .c_str());
  } else {
    std::printf(
        "bulk-upload: %zu views in %zu objects: %u created, %u skipped "
        "(already stored), %u failed",
        uploaded, objects, r.created, r.duplicates,
        r.failed + static_cast<uint32_t>(unreadable));
    if (unreadable > 0) std::printf(" (%zu unreadable)", unreadable);
    if (!not_clouds.empty()) {
      std::printf("; %zu files skipped that hold no points (e.g. %s)",
                  not_clouds.size(),
                  fs::path(not_clouds.front()).filename().string().c_str());
    }
    if (ignored > 0) std::printf("; %zu other files ignored", ignored);
    std::printf("\n");
  }
}

int BulkUploadCommand(const Globals& g, const std::string& dir,
                      const InputFlags& flags, bool as_json) {
  const std::optional<ViewListing> listing = FindViews(dir);
  if (!listing) return kExitUsage;
  const std::vector<ViewFile>& views = listing->views;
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
      std::printf("%s\n", json{{"file", file}, {kind, error}}.dump().c_str());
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
      std::printf("%s\n", json{{"error", r.status().ToString()},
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
  PrintBulkSummary(as_json, *r, uploaded, interrupted, listing->objects.size(),
                   unreadable, not_clouds, listing->ignored);
  if (r->failed > 0) return kExitServer;
  if (interrupted) return kExitInterrupted;
  if (unreadable > 0) return kExitUsage;
  return kExitOk;
}

}  // namespace

Command MakeBulkUploadCommand(CLI::App* parent) {
  auto f = std::make_shared<BulkUploadFlags>();
  CLI::App* bulk = parent->add_subcommand(
      "bulk-upload", "Upload DIR/<object>/<view files> over one stream");
  bulk->add_option("DIR", f->dir, "Folder of object folders")->required();
  bulk->add_flag("--json", f->json,
                 "One JSON line per failed or skipped file, then the summary");
  internal::AddInputFlags(bulk, &f->input, false);
  return {bulk, [f](const Globals& g) {
            return BulkUploadCommand(g, f->dir, f->input, f->json);
          }};
}

}  // namespace mugshot::cli
