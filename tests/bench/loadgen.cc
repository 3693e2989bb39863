// loadgen - end-to-end load generator for mugshotd, using our own C++ client
// (mugshot::client). Every phase is bounded by a request count and a
// duration. Phases:
//   1. ingest:   bulk AddViews (one client stream) of the VFH-kitchen
//                clusters plus the milk carton, then jittered copies
//                (translated by whole millimetres, so each is a new view),
//                durable views/s (the server commits each view before it is
//                counted).
//   2. latency:  Classify of a real VGA RGB-D frame (RVL + JPEG 90), one
//                client, client-side and server-side p50/p95/p99.
//   3. throughput: 1/4/8 concurrent clients (one channel each), frames/s
//                of the server: each client sends the frame it encoded once
//                (Client::Encode), as clients on other machines would cost
//                this one nothing; then the highest concurrency again with
//                every request encoded by its client on these same cores
//                (classify<N>c_client_encode).
//   4. cold start (--spawn only): a database with N views is written
//                directly with SQLite, mugshotd is spawned on it, and the
//                time until grpc.health answers SERVING is measured, plus
//                VmRSS then and the RSS per view relative to an empty
//                database, and the first Classify (lazy index build);
//                then a restart on the same views (restart.*), which reads
//                back the prepared-models snapshot the first start stored.
// Prints "[figure] ..." lines and writes a JSON summary with --out.
#include <fcntl.h>
#include <signal.h>
#include <sqlite3.h>
#include <sys/wait.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <random>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "bench_common.h"
#include "mugshot/client/client.h"
#include "mugshot/client/pcl_adapter.h"
#include "mugshot/core/descriptors.h"
#include "mugshot/db/database.h"

namespace {

namespace fs = std::filesystem;
namespace mc = mugshot::client;
using Clock = std::chrono::steady_clock;

double MsSince(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

double Percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const double pos = p * (v.size() - 1);
  const std::size_t lo = static_cast<std::size_t>(std::floor(pos));
  const std::size_t hi = std::min(lo + 1, v.size() - 1);
  return v[lo] + (v[hi] - v[lo]) * (pos - lo);
}

// ------------------------------------------------------------ the server

struct Server {
  pid_t pid = -1;
  std::string target;
};

long RssKb(pid_t pid, const char* key = "VmRSS:") {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind(key, 0) == 0)
      return std::atol(line.c_str() + std::strlen(key));
  }
  return -1;
}

// Spawns `path --db db --listen 127.0.0.1:0` and waits (at most timeout) for
// its "mugshotd listening on HOST:PORT" line. stderr goes to log.
bool Spawn(const std::string& path, const std::string& db,
           const std::string& log, int workers, Server* out,
           double timeout_s = 120) {
  int fds[2];
  if (pipe(fds) != 0) return false;
  const pid_t pid = fork();
  if (pid < 0) return false;
  if (pid == 0) {
    dup2(fds[1], STDOUT_FILENO);
    const int err = open(log.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
    if (err >= 0) dup2(err, STDERR_FILENO);
    close(fds[0]);
    close(fds[1]);
    std::vector<std::string> args = {
        path, "--db", db, "--listen", "127.0.0.1:0", "--log-level", "warn"};
    if (workers > 0) {
      args.push_back("--workers");
      args.push_back(std::to_string(workers));
    }
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    execv(path.c_str(), argv.data());
    _exit(127);
  }
  close(fds[1]);
  out->pid = pid;
  std::string buf;
  const auto t0 = Clock::now();
  const std::string marker = "mugshotd listening on ";
  while (MsSince(t0) < timeout_s * 1000) {
    char c;
    const ssize_t n = read(fds[0], &c, 1);
    if (n <= 0) break;
    if (c == '\n') {
      if (buf.rfind(marker, 0) == 0) {
        out->target = buf.substr(marker.size());
        close(fds[0]);
        return true;
      }
      buf.clear();
    } else {
      buf.push_back(c);
    }
  }
  close(fds[0]);
  return false;
}

void Stop(Server* s) {
  if (s->pid <= 0) return;
  kill(s->pid, SIGTERM);
  int status = 0;
  for (int i = 0; i < 200; ++i) {
    if (waitpid(s->pid, &status, WNOHANG) == s->pid) {
      s->pid = -1;
      return;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  kill(s->pid, SIGKILL);
  waitpid(s->pid, &status, 0);
  s->pid = -1;
}

bool WaitServing(const mc::Client& client, double timeout_s) {
  const auto t0 = Clock::now();
  mc::CallOptions call;
  call.timeout = std::chrono::milliseconds(500);
  while (MsSince(t0) < timeout_s * 1000) {
    auto h = client.CheckHealth("", call);
    if (h.ok() && *h == mc::HealthStatus::kServing) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  return false;
}

// ------------------------------------------------------------ the inputs

struct Inputs {
  std::vector<mc::ViewUpload> base_views;  // kitchen clusters + milk
  mc::CloudInput frame;
  mc::EncodedCloud encoded;                          // `frame`, encoded once
  std::vector<mugshot::ViewDescriptor> descriptors;  // of the base views
  std::vector<std::string> labels;
};

bool LoadInputs(bool tiny, Inputs* in) {
  using mugshot::bench::DataDir;
  auto clusters = mugshot::bench::LoadKitchenClusters(tiny ? 6 : 1000);
  pcl::PointCloud<pcl::PointXYZRGB>::Ptr milk(
      new pcl::PointCloud<pcl::PointXYZRGB>);
  if (pcl::io::loadPCDFile(DataDir() + "/pcl-scenes/milk_color.pcd", *milk) ==
      0) {
    clusters.push_back({"milk", "milk_color.pcd", milk});
  }
  const mugshot::DescriptorOptions dopts;
  for (const auto& c : clusters) {
    mc::ViewUpload v;
    v.object = c.label;
    v.cloud.data = mc::ClusterFromPcl(*c.cloud);
    v.cloud.kind = mc::CloudKind::kCluster;
    v.metadata["source"] = fs::path(c.path).filename().string();
    in->base_views.push_back(std::move(v));
    auto d = mugshot::ComputeDescriptors(*c.cloud, std::nullopt, dopts);
    if (d.ok()) {
      in->descriptors.push_back(std::move(d).value());
      in->labels.push_back(c.label);
    }
  }
  pcl::PointCloud<pcl::PointXYZRGB> scene;
  if (pcl::io::loadPCDFile(
          DataDir() + "/pcl-scenes/milk_cartoon_all_small_clorox.pcd", scene) !=
      0) {
    std::fprintf(stderr, "loadgen: cannot read the milk scene\n");
    return false;
  }
  auto frame = mc::CloudInputFromPcl(scene);
  if (!frame.ok()) {
    std::fprintf(stderr, "loadgen: %s\n", frame.status().ToString().c_str());
    return false;
  }
  in->frame = std::move(frame).value();
  auto encoded = mc::Client::Encode(in->frame);
  if (!encoded.ok()) {
    std::fprintf(stderr, "loadgen: %s\n", encoded.status().ToString().c_str());
    return false;
  }
  in->encoded = std::move(encoded).value();
  return !in->base_views.empty();
}

mc::ViewUpload Jittered(const mc::ViewUpload& base, int copy) {
  mc::ViewUpload v = base;
  auto& pts = std::get<mc::ClusterInput>(v.cloud.data).points;
  // Whole millimetres survive the 1 mm quantisation, so each copy has a new
  // content hash; the shape (and so the descriptor) is unchanged.
  const float dx = 0.001f * static_cast<float>(copy % 50 + 1);
  const float dz = 0.001f * static_cast<float>(copy / 50);
  for (std::size_t i = 0; i < pts.size(); ++i) {
    pts.xyz[3 * i] += dx;
    pts.xyz[3 * i + 2] += dz;
  }
  v.metadata["copy"] = std::to_string(copy);
  return v;
}

// ------------------------------------------------------------ phases

struct Report {
  std::ostringstream json;
  bool first = true;
  void Add(const std::string& key, double value) {
    json << (first ? "" : ",\n") << "  \"" << key << "\": " << value;
    first = false;
    std::printf("[figure] %s: %.3f\n", key.c_str(), value);
    std::fflush(stdout);
  }
};

bool Ingest(const mc::Client& client, const Inputs& in, std::size_t count,
            int first_copy, const std::string& key, Report* report) {
  std::size_t next_index = 0;
  auto next = [&](mc::ViewUpload* out) {
    if (next_index >= count) return false;
    const std::size_t b = next_index % in.base_views.size();
    const int copy =
        first_copy + static_cast<int>(next_index / in.base_views.size());
    *out = copy == 0 ? in.base_views[b] : Jittered(in.base_views[b], copy);
    ++next_index;
    return true;
  };
  mc::CallOptions call;
  call.timeout = std::chrono::milliseconds(600'000);
  const auto t0 = Clock::now();
  auto r = client.AddViews(next, {}, call);
  const double ms = MsSince(t0);
  if (!r.ok()) {
    std::fprintf(stderr, "loadgen: AddViews: %s\n",
                 r.status().ToString().c_str());
    return false;
  }
  report->Add(key + ".received", r->received);
  report->Add(key + ".created", r->created);
  report->Add(key + ".failed", r->failed);
  report->Add(key + ".seconds", ms / 1000);
  report->Add(key + ".durable_views_per_s", r->created / (ms / 1000));
  for (std::size_t i = 0; i < std::min<std::size_t>(3, r->errors.size()); ++i) {
    std::fprintf(stderr, "loadgen: %s\n", r->errors[i].c_str());
  }
  return true;
}

void Latency(const mc::Client& client, const Inputs& in, std::size_t requests,
             double duration_s, Report* report) {
  std::vector<double> client_ms, server_ms, seg_ms, desc_ms, match_ms,
      decode_ms;
  std::size_t errors = 0, objects = 0;
  const auto t0 = Clock::now();
  while (client_ms.size() + errors < requests &&
         MsSince(t0) < duration_s * 1000) {
    const auto t = Clock::now();
    auto r = client.Classify(in.frame);
    const double ms = MsSince(t);
    if (!r.ok()) {
      if (errors++ == 0) {
        std::fprintf(stderr, "loadgen: Classify: %s\n",
                     r.status().ToString().c_str());
      }
      continue;
    }
    client_ms.push_back(ms);
    server_ms.push_back(r->timings.total_ms);
    seg_ms.push_back(r->timings.segmentation_ms);
    desc_ms.push_back(r->timings.descriptors_ms);
    match_ms.push_back(r->timings.matching_ms);
    decode_ms.push_back(r->timings.decode_ms);
    objects = r->objects.size();
  }
  report->Add("classify1.requests", client_ms.size());
  report->Add("classify1.errors", errors);
  report->Add("classify1.objects", objects);
  for (double p : {0.5, 0.95, 0.99}) {
    const std::string s = std::to_string(static_cast<int>(p * 100));
    report->Add("classify1.client_p" + s + "_ms", Percentile(client_ms, p));
    report->Add("classify1.server_p" + s + "_ms", Percentile(server_ms, p));
  }
  report->Add("classify1.server_p50_decode_ms", Percentile(decode_ms, 0.5));
  report->Add("classify1.server_p50_segmentation_ms", Percentile(seg_ms, 0.5));
  report->Add("classify1.server_p50_descriptors_ms", Percentile(desc_ms, 0.5));
  report->Add("classify1.server_p50_matching_ms", Percentile(match_ms, 0.5));
}

// encode_each: every request is encoded by its client (else the frame
// encoded once is sent).
void Throughput(const std::string& target, const Inputs& in, int clients,
                std::size_t max_requests, double duration_s, bool encode_each,
                Report* report) {
  std::vector<std::unique_ptr<mc::Client>> cs;
  for (int i = 0; i < clients; ++i) cs.push_back(mc::Client::Create(target));
  std::atomic<std::size_t> ok{0}, errors{0}, issued{0};
  std::vector<double> all_ms;
  std::mutex mu;
  const auto t0 = Clock::now();
  std::vector<std::thread> threads;
  for (int i = 0; i < clients; ++i) {
    threads.emplace_back([&, i] {
      std::vector<double> mine;
      while (MsSince(t0) < duration_s * 1000 && issued++ < max_requests) {
        const auto t = Clock::now();
        auto r = encode_each ? cs[i]->Classify(in.frame)
                             : cs[i]->Classify(in.encoded);
        if (r.ok()) {
          mine.push_back(MsSince(t));
          ++ok;
        } else {
          ++errors;
        }
      }
      std::lock_guard<std::mutex> lock(mu);
      all_ms.insert(all_ms.end(), mine.begin(), mine.end());
    });
  }
  for (auto& t : threads) t.join();
  const double s = MsSince(t0) / 1000;
  const std::string k = "classify" + std::to_string(clients) + "c" +
                        (encode_each ? "_client_encode" : "");
  report->Add(k + ".ok", ok.load());
  report->Add(k + ".errors", errors.load());
  report->Add(k + ".frames_per_s", ok.load() / s);
  report->Add(k + ".client_p50_ms", Percentile(all_ms, 0.5));
  report->Add(k + ".client_p99_ms", Percentile(all_ms, 0.99));
}

std::string FloatsBlob(const std::vector<float>& v) {
  std::string out(v.size() * 4, '\0');
  for (std::size_t i = 0; i < v.size(); ++i) {
    uint32_t bits;
    std::memcpy(&bits, &v[i], 4);
    for (int b = 0; b < 4; ++b)
      out[4 * i + b] = static_cast<char>(bits >> (8 * b));
  }
  return out;
}

// A database of n views: perturbed copies of the real descriptors. The schema
// comes from mugshot::db (Database::Open creates it); the rows are written
// in one SQLite transaction because n fsync'ed AddView calls would take
// minutes. Cluster blobs are left empty (startup does not read them).
bool PrepareColdDb(const std::string& path, const Inputs& in, std::size_t n) {
  fs::remove(path);
  fs::remove(path + "-wal");
  fs::remove(path + "-shm");
  {
    auto db = mugshot::db::Database::Open(path);
    if (!db.ok()) {
      std::fprintf(stderr, "loadgen: %s\n", db.status().ToString().c_str());
      return false;
    }
    // What mugshotd checks at startup (server/startup.h); the descriptors
    // below were computed with the default options.
    mugshot::Status s = (*db)->PutSetting(
        "descriptor_settings", mugshot::DescriptorOptions().Fingerprint());
    if (!s.ok()) {
      std::fprintf(stderr, "loadgen: %s\n", s.ToString().c_str());
      return false;
    }
  }
  sqlite3* db = nullptr;
  if (sqlite3_open(path.c_str(), &db) != SQLITE_OK) return false;
  sqlite3_exec(db, "PRAGMA synchronous=OFF; BEGIN", nullptr, nullptr, nullptr);
  std::vector<std::string> labels = in.labels;
  std::sort(labels.begin(), labels.end());
  labels.erase(std::unique(labels.begin(), labels.end()), labels.end());
  for (const std::string& l : labels) {
    sqlite3_stmt* st;
    sqlite3_prepare_v2(db,
                       "INSERT INTO objects(name, created_ms) VALUES(?1, 1)",
                       -1, &st, nullptr);
    sqlite3_bind_text(st, 1, l.c_str(), -1, SQLITE_TRANSIENT);
    sqlite3_step(st);
    sqlite3_finalize(st);
  }
  sqlite3_stmt* st;
  sqlite3_prepare_v2(
      db,
      "INSERT INTO views(object_id, content_hash, vfh, color, height_m, "
      "major_m, minor_m, plane_known, range_m, num_points, cluster, "
      "cluster_points, cluster_quantum_m, plane, metadata, created_ms) "
      "VALUES((SELECT id FROM objects WHERE name = ?1), ?2, ?3, ?4, ?5, ?6, "
      "?7, 0, ?8, ?9, x'', 0, 0.001, x'', '{}', 1)",
      -1, &st, nullptr);
  std::mt19937 rng(7u);
  std::normal_distribution<float> noise(0.0f, 0.3f);
  bool ok = true;
  for (std::size_t i = 0; i < n && ok; ++i) {
    const std::size_t b = i % in.descriptors.size();
    const mugshot::ViewDescriptor& d = in.descriptors[b];
    std::vector<float> vfh = d.vfh;
    double sum = 0;
    for (float& v : vfh) sum += v *= std::exp(noise(rng));
    for (float& v : vfh) v = static_cast<float>(v / sum);
    const std::string vb = FloatsBlob(vfh), cb = FloatsBlob(d.color);
    const std::string hash = "bench-" + std::to_string(i);
    sqlite3_bind_text(st, 1, in.labels[b].c_str(), -1, SQLITE_TRANSIENT);
    sqlite3_bind_text(st, 2, hash.c_str(), -1, SQLITE_TRANSIENT);
    sqlite3_bind_blob(st, 3, vb.data(), vb.size(), SQLITE_TRANSIENT);
    sqlite3_bind_blob(st, 4, cb.data(), cb.size(), SQLITE_TRANSIENT);
    sqlite3_bind_double(st, 5, d.geometry.height_m);
    sqlite3_bind_double(st, 6, d.geometry.major_m);
    sqlite3_bind_double(st, 7, d.geometry.minor_m);
    sqlite3_bind_double(st, 8, d.range_m);
    sqlite3_bind_int(st, 9, d.num_points);
    ok = sqlite3_step(st) == SQLITE_DONE;
    if (!ok) std::fprintf(stderr, "loadgen: insert: %s\n", sqlite3_errmsg(db));
    sqlite3_reset(st);
  }
  sqlite3_finalize(st);
  sqlite3_exec(db, ok ? "COMMIT" : "ROLLBACK", nullptr, nullptr, nullptr);
  sqlite3_close(db);
  return ok;
}

// Spawns mugshotd on db and measures the time to SERVING and the RSS.
bool ColdStart(const std::string& mugshotd, const std::string& db,
               const std::string& log, const Inputs& in, const std::string& key,
               bool classify, Report* report, long* rss_kb) {
  Server s;
  const auto t0 = Clock::now();
  if (!Spawn(mugshotd, db, log, 0, &s)) {
    std::fprintf(stderr, "loadgen: mugshotd did not start on %s (see %s)\n",
                 db.c_str(), log.c_str());
    Stop(&s);
    return false;
  }
  const double listen_ms = MsSince(t0);
  auto client = mc::Client::Create(s.target);
  const bool serving = WaitServing(*client, 120);
  const double serving_ms = MsSince(t0);
  *rss_kb = RssKb(s.pid);
  report->Add(key + ".listening_ms", listen_ms);
  report->Add(key + ".serving_ms", serving ? serving_ms : -1);
  report->Add(key + ".rss_kb", *rss_kb);
  if (classify) {
    const auto t1 = Clock::now();
    // Bounded: the first Classify builds the kd-trees and the rejection
    // thresholds lazily; a timeout is reported as -1.
    mc::CallOptions call;
    call.timeout = std::chrono::milliseconds(90'000);
    auto r = client->Classify(in.frame, {}, call);
    report->Add(key + ".first_classify_ms", r.ok() ? MsSince(t1) : -1);
    if (!r.ok()) {
      std::fprintf(stderr, "loadgen: %s\n", r.status().ToString().c_str());
    }
    const auto t2 = Clock::now();
    r = client->Classify(in.frame, {}, call);
    report->Add(key + ".second_classify_ms", r.ok() ? MsSince(t2) : -1);
    report->Add(key + ".rss_after_classify_kb", RssKb(s.pid));
  }
  Stop(&s);
  return serving;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"loadgen - mugshotd load generator (see docs/PERFORMANCE.md)"};
  std::string server_target, spawn_path, workdir, out_path;
  bool tiny = false, cold_only = false;
  std::size_t ingest_extra = 500, requests = 300, cold_views = 100000;
  double duration_s = 20;
  std::vector<int> concurrency = {1, 4, 8};
  int workers = 0;
  auto* g = app.add_option_group("server");
  g->add_option("--server", server_target, "HOST:PORT of a running mugshotd");
  g->add_option("--spawn", spawn_path, "path of mugshotd to start (own db)");
  g->require_option(1);
  app.add_option("--workdir", workdir,
                 "folder for spawned databases and logs "
                 "(default: a new folder under /tmp)");
  app.add_option("--workers", workers, "--workers of the spawned mugshotd");
  app.add_flag("--tiny", tiny, "smoke run: a few requests, 1 s phases");
  app.add_option("--ingest", ingest_extra, "extra jittered views to ingest")
      ->capture_default_str();
  app.add_option("--requests", requests, "Classify requests per phase (max)")
      ->capture_default_str();
  app.add_option("--duration", duration_s, "seconds per Classify phase (max)")
      ->capture_default_str();
  app.add_option("--clients", concurrency, "concurrency levels")
      ->capture_default_str();
  app.add_option("--cold-start-views", cold_views,
                 "views in the cold-start database (0 = skip; --spawn only)")
      ->capture_default_str();
  app.add_option("--out", out_path, "JSON summary file");
  app.add_flag("--cold-only", cold_only,
               "run only the cold-start phase (needs --spawn)");
  CLI11_PARSE(app, argc, argv);
  if (tiny) {
    ingest_extra = std::min<std::size_t>(ingest_extra, 6);
    requests = std::min<std::size_t>(requests, 3);
    duration_s = std::min(duration_s, 2.0);
    cold_views = std::min<std::size_t>(cold_views, 200);
  }

  Inputs in;
  if (!LoadInputs(tiny, &in)) return 1;
  if (workdir.empty()) {
    char tmpl[] = "/tmp/mugshot-loadgen-XXXXXX";
    if (!mkdtemp(tmpl)) return 1;
    workdir = tmpl;
  }
  fs::create_directories(workdir);
  Report report;
  Server server;
  std::string target = server_target;
  int rc = 0;
  if (cold_only && spawn_path.empty()) {
    std::fprintf(stderr, "loadgen: --cold-only needs --spawn\n");
    return 1;
  }
  if (!cold_only) {
    if (!spawn_path.empty()) {
      const std::string db = workdir + "/serve.db";
      fs::remove(db);
      fs::remove(db + "-wal");
      fs::remove(db + "-shm");
      if (!Spawn(spawn_path, db, workdir + "/mugshotd.log", workers, &server)) {
        std::fprintf(stderr, "loadgen: mugshotd did not start (see %s)\n",
                     (workdir + "/mugshotd.log").c_str());
        Stop(&server);
        return 1;
      }
      target = server.target;
    }
    auto client = mc::Client::Create(target);
    if (!WaitServing(*client, 60)) {
      std::fprintf(stderr, "loadgen: %s is not serving\n", target.c_str());
      rc = 1;
    }
    // Models first: the base views, once.
    if (rc == 0 && !Ingest(*client, in, in.base_views.size(), 0,
                           "ingest_models", &report)) {
      rc = 1;
    }
    if (rc == 0) {
      // Warm-up: connection, lazy thresholds.
      for (int i = 0; i < 2; ++i) (void)client->Classify(in.frame);
      Latency(*client, in, requests, duration_s, &report);
      for (int c : concurrency) {
        Throughput(target, in, c, requests * std::max(1, c / 2), duration_s / 2,
                   /*encode_each=*/false, &report);
      }
      if (!concurrency.empty()) {
        const int c = *std::max_element(concurrency.begin(), concurrency.end());
        Throughput(target, in, c, requests * std::max(1, c / 2), duration_s / 2,
                   /*encode_each=*/true, &report);
      }
      // Bulk ingest last, so that Classify above ran against the base models.
      if (ingest_extra > 0 &&
          !Ingest(*client, in, ingest_extra, 1, "ingest_bulk", &report)) {
        rc = 1;
      }
    }
    Stop(&server);
  }  // !cold_only

  if (rc == 0 && !spawn_path.empty() && cold_views > 0 &&
      !in.descriptors.empty()) {
    const std::string empty_db = workdir + "/empty.db";
    const std::string cold_db = workdir + "/cold.db";
    long rss_empty = 0, rss_cold = 0;
    const auto t0 = Clock::now();
    if (PrepareColdDb(empty_db, in, 0) &&
        PrepareColdDb(cold_db, in, cold_views)) {
      report.Add("cold.prepare_s", MsSince(t0) / 1000);
      report.Add("cold.views", cold_views);
      report.Add("cold.db_bytes", fs::file_size(cold_db));
      if (ColdStart(spawn_path, empty_db, workdir + "/cold.log", in,
                    "cold_empty", false, &report, &rss_empty) &&
          ColdStart(spawn_path, cold_db, workdir + "/cold.log", in, "cold",
                    true, &report, &rss_cold)) {
        report.Add("cold.rss_bytes_per_view",
                   1024.0 * (rss_cold - rss_empty) / cold_views);
        // The same views again: the first start stored its prepared-models
        // snapshot, which this one reads back instead of recomputing.
        long rss_restart = 0;
        if (!ColdStart(spawn_path, cold_db, workdir + "/cold.log", in,
                       "restart", true, &report, &rss_restart)) {
          rc = 1;
        }
      } else {
        rc = 1;
      }
    } else {
      rc = 1;
    }
  }
  if (!out_path.empty()) {
    std::ofstream out(out_path);
    out << "{\n" << report.json.str() << "\n}\n";
  }
  std::printf("loadgen: %s (workdir %s)\n", rc == 0 ? "done" : "FAILED",
              workdir.c_str());
  return rc;
}
