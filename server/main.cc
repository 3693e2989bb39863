// mugshotd: the mugshot recognition server. See `mugshotd --help`.
#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/grpcpp.h>
#include <grpcpp/health_check_service_interface.h>
#include <signal.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <string>
#include <system_error>
#include <thread>

#include "access.h"
#include "health_watch.h"
#include "mugshot/wire/address.h"
#include "follower.h"
#include "mugshot/core/classifier.h"
#include "mugshot/db/database.h"
#include "replication.h"
#include "service.h"
#include "startup.h"
#include "text.h"
#include "thread_pool.h"

#ifndef MUGSHOT_VERSION
#define MUGSHOT_VERSION "unknown"
#endif

namespace {

namespace fs = std::filesystem;

std::string DefaultDbPath() {
  fs::path base;
  if (const char* xdg = std::getenv("XDG_DATA_HOME"); xdg && *xdg) {
    base = xdg;
  } else if (const char* home = std::getenv("HOME"); home && *home) {
    base = fs::path(home) / ".local" / "share";
  } else {
    base = ".";
  }
  return (base / "mugshot" / "mugshot.db").string();
}

// "127.0.0.1:0" -> "127.0.0.1"; "[::1]:0" -> "[::1]".
std::string HostOf(const std::string& listen) {
  const auto colon = listen.rfind(':');
  return colon == std::string::npos ? listen : listen.substr(0, colon);
}

int Run(int argc, char** argv) {
  CLI::App app{
      "mugshotd - the mugshot 3D object recognition server (gRPC, "
      "mugshot.v1.Mugshot).\n"
      "Serves grpc.health.v1 and server reflection. Logs go to stderr; the "
      "only stdout line is\n  mugshotd listening on HOST:PORT\n"
      "printed once the port is bound (use --listen 127.0.0.1:0 for a free "
      "port). SIGTERM/SIGINT shut down gracefully: in-flight requests finish "
      "(up to --shutdown-grace-s), then the database is closed."};
  std::string db_path = DefaultDbPath();
  std::string listen = "127.0.0.1:50051";
  unsigned workers = std::max(1u, std::thread::hardware_concurrency());
  std::size_t queue_limit = 64;
  unsigned max_message_mb = 64;
  bool reindex = false;
  std::string log_level = "info";
  double grace_s = 10.0;
  app.add_option("--db", db_path,
                 "SQLite model database; created with its folders if missing "
                 "(default $XDG_DATA_HOME/mugshot/mugshot.db, else "
                 "~/.local/share/mugshot/mugshot.db)")
      ->capture_default_str();
  app.add_option("--listen", listen,
                 "HOST:PORT to listen on; port 0 picks a free port (given "
                 "twice, the last wins)")
      ->capture_default_str()
      ->take_last()
      ->check([](const std::string& a) {
        const mugshot::Status s = mugshot::wire::ValidateAddress(a);
        return s.ok() ? std::string() : s.message();
      });
  app.add_option("--workers", workers,
                 "worker threads doing the recognition and database work "
                 "(default: hardware threads)")
      ->capture_default_str()
      ->check(CLI::Range(1u, 1024u));
  app.add_option("--queue-limit", queue_limit,
                 "requests waiting for a worker beyond which new ones get "
                 "RESOURCE_EXHAUSTED")
      ->capture_default_str()
      ->check(CLI::Range(static_cast<std::size_t>(1),
                         static_cast<std::size_t>(100000)));
  app.add_option("--max-message-mb", max_message_mb,
                 "largest request or response in MiB; larger ones get "
                 "RESOURCE_EXHAUSTED. The default fits the largest legal "
                 "frame (4096x3072 depth + colour)")
      ->capture_default_str()
      ->check(CLI::Range(1u, 2047u));
  app.add_flag("--reindex", reindex,
               "recompute every view's descriptors from its stored cluster "
               "(needed when the descriptor settings changed), then serve");
  app.add_option("--log-level", log_level,
                 "trace, debug, info, warn, error, critical or off")
      ->capture_default_str()
      ->check(CLI::IsMember(
          {"trace", "debug", "info", "warn", "error", "critical", "off"}));
  app.add_option("--shutdown-grace-s", grace_s,
                 "seconds in-flight requests get to finish at shutdown "
                 "before they are cancelled")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 3600.0));
  std::string replica_of;
  std::string replica_token_file;
  app.add_option("--replica-of", replica_of,
                 "run as a read replica of the writer at HOST:PORT: follow "
                 "its WatchViews stream into --db (which must be empty or a "
                 "copy made by following the same writer), serve Classify, "
                 "ListObjects and GetInfo, refuse writes with "
                 "FAILED_PRECONDITION (docs/DEPLOY.md, Read replicas)");
  app.add_option("--replica-token-file", replica_token_file,
                 "file whose first line is the bearer token (role read) the "
                 "replica sends to a writer that runs --auth-token-file; "
                 "re-read at every reconnect (token rotation)");
  mugshot::server::ReplicaTls replica_tls;
  app.add_option("--replica-tls-ca", replica_tls.ca,
                 "PEM CA that verifies a writer running TLS (turns on TLS "
                 "towards the writer)");
  app.add_option("--replica-tls-cert", replica_tls.cert,
                 "PEM client certificate for a writer that runs mutual TLS "
                 "(--tls-ca); with --replica-tls-key");
  app.add_option("--replica-tls-key", replica_tls.key,
                 "PEM key of --replica-tls-cert");
  mugshot::server::AccessFlags access_flags;
  mugshot::server::AddAccessFlags(app, &access_flags);
  app.set_version_flag("--version", MUGSHOT_VERSION);
  CLI11_PARSE(app, argc, argv);

  auto logger = spdlog::stderr_color_mt("mugshotd");
  spdlog::set_default_logger(logger);
  spdlog::set_level(spdlog::level::from_str(log_level));

  // Block the shutdown signals before any thread exists so that every
  // thread inherits the mask and only sigwait below receives them.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGTERM);
  sigaddset(&signals, SIGHUP);  // reloads --auth-token-file
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);

  // Before the database: a bad certificate or token file fails fast, and
  // nothing ever listens with weaker settings than asked for. After the
  // mask: creating credentials starts gRPC's threads.
  auto access_or = mugshot::server::LoadAccess(access_flags);
  if (!access_or.ok()) {
    spdlog::error("refusing to start: {}", access_or.status().message());
    return 1;
  }
  const mugshot::server::AccessSettings access = std::move(access_or).value();

  std::error_code ec;
  const fs::path parent = fs::path(db_path).parent_path();
  if (!parent.empty() && db_path != ":memory:") {
    fs::create_directories(parent, ec);
    if (ec) {
      spdlog::error("cannot create {}: {}", parent.string(), ec.message());
      return 1;
    }
  }
  auto db_or = mugshot::db::Database::Open(db_path);
  if (!db_or.ok()) {
    spdlog::error("cannot open database {}: {}", db_path,
                  db_or.status().ToString());
    return 1;
  }
  std::unique_ptr<mugshot::db::Database> db = std::move(db_or).value();

  mugshot::server::ServiceConfig config;
  config.version = MUGSHOT_VERSION;
  config.max_message_bytes = static_cast<uint64_t>(max_message_mb) << 20;
  if (access.authorizer) {
    config.authorizer =
        std::make_shared<mugshot::server::AuthorizerSlot>(access.authorizer);
  }
  config.replica_of = replica_of;

  std::size_t reindexed = 0;
  mugshot::Status s = mugshot::server::CheckDescriptorSettings(
      *db, config.defaults.descriptors, reindex, &reindexed);
  if (!s.ok()) {
    spdlog::error("refusing to start: {}", s.ToString());
    return 1;
  }
  if (reindex) spdlog::info("reindexed {} views", reindexed);

  mugshot::ModelSet models;
  mugshot::server::LoadReport load;
  s = mugshot::server::LoadModels(*db, models, &load);
  if (!s.ok()) {
    spdlog::error("refusing to start: {}", s.ToString());
    return 1;
  }
  const std::size_t loaded = load.loaded;
  spdlog::info("database {}: {} views loaded", db->path(), loaded);
  if (!load.skipped.empty()) {
    constexpr std::size_t kListed = 20;
    spdlog::error(
        "database {}: {} stored views cannot be indexed by this version and "
        "are NOT served; delete each with `mugshot delete-view ID` (and "
        "re-add it under a valid name), or run mugshotd --reindex if its "
        "descriptors are stale:",
        db->path(), load.skipped.size());
    for (std::size_t i = 0; i < load.skipped.size() && i < kListed; ++i) {
      const auto& v = load.skipped[i];
      spdlog::error("  view {} of \"{}\": {}", v.id,
                    mugshot::server::Printable(v.object),
                    v.reason.message());
    }
    if (load.skipped.size() > kListed) {
      spdlog::error("  ... and {} more", load.skipped.size() - kListed);
    }
  }
  // A restart of unchanged views takes the index's lists and the
  // calibration back from the database instead of recomputing them.
  auto prepared_key =
      mugshot::server::PreparedKey(*db, config.defaults.descriptors);
  if (prepared_key.ok() && loaded > 0) {
    mugshot::server::RestorePrepared(*db, models, *prepared_key);
  }
  const bool was_prepared = models.IsPrepared(config.defaults.classify);
  s = mugshot::server::PrepareModels(models, config.defaults.classify);
  if (!s.ok()) {
    spdlog::error("refusing to start: {}", s.ToString());
    return 1;
  }
  if (prepared_key.ok() && loaded > 0 && !was_prepared) {
    (void)mugshot::server::SavePrepared(*db, models, *prepared_key);
  }

  mugshot::server::ThreadPool pool(workers, queue_limit);
  // Classify calls on more than twice a VGA frame's points run here, on one
  // worker fewer than the main pool (at least one), so that they can never
  // take every worker from ordinary frames.
  mugshot::server::ThreadPool large_pool(workers > 1 ? workers - 1 : 1,
                                         queue_limit);
  mugshot::server::MugshotService service(db.get(), &models, &pool, config,
                                          &large_pool);

  // Replication: every server streams its change log (WatchViews); a
  // replica also follows its writer. See replication.h and follower.h.
  auto replication_or = mugshot::server::SetUpReplication(
      db.get(), &models, &service, config.defaults.descriptors.Fingerprint(),
      config.max_message_bytes, replica_of, replica_token_file, replica_tls);
  if (!replication_or.ok()) {
    spdlog::error("refusing to start: {}", replication_or.status().ToString());
    return 1;
  }
  std::unique_ptr<mugshot::server::Replication> replication =
      std::move(replication_or).value();

  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  int port = 0;
  builder.AddListeningPort(listen, access.credentials, &port);
  builder.SetMaxReceiveMessageSize(static_cast<int>(config.max_message_bytes));
  builder.SetMaxSendMessageSize(static_cast<int>(config.max_message_bytes));
  builder.RegisterService(&service);
  std::unique_ptr<grpc::Server> server = builder.BuildAndStart();
  if (!server || port == 0) {
    spdlog::error("cannot listen on {}", listen);
    return 1;
  }
  std::printf("mugshotd listening on %s:%d\n", HostOf(listen).c_str(), port);
  std::fflush(stdout);
  mugshot::server::LogAccess(access);
  mugshot::server::WarnIfExposed(HostOf(listen), access);
  replication->StartFollowing();
  mugshot::server::HealthWatch health_watch(&pool, server.get(),
                                            std::chrono::seconds(2),
                                            std::chrono::milliseconds(500));
  spdlog::info("mugshotd {} serving on {}:{} ({} workers and {} for large "
               "frames, queue limit {}, max message {} MiB)",
               MUGSHOT_VERSION, HostOf(listen), port, pool.workers(),
               large_pool.workers(), queue_limit, max_message_mb);

  int sig = 0;
  for (;;) {
    sigwait(&signals, &sig);
    if (sig != SIGHUP) break;
    // Token rotation without a restart. A file that does not parse keeps
    // the tokens in force: a typo must not lock every client out.
    if (!config.authorizer) {
      spdlog::warn("SIGHUP: no --auth-token-file to reload");
      continue;
    }
    auto reloaded =
        mugshot::server::Authorizer::FromFile(access_flags.token_file);
    if (!reloaded.ok()) {
      spdlog::error("SIGHUP: kept the previous tokens: {}",
                    reloaded.status().message());
      continue;
    }
    auto tokens = std::make_shared<const mugshot::server::Authorizer>(
        std::move(reloaded).value());
    spdlog::info("SIGHUP: reloaded {}: {} read, {} write tokens",
                 access_flags.token_file, tokens->read_tokens(),
                 tokens->write_tokens());
    config.authorizer->Set(std::move(tokens));
  }
  spdlog::info("signal {} received: shutting down", sig);
  health_watch.Stop();
  replication->BeginShutdown();  // ends the never-ending WatchViews streams
  // Stop accepting; in-flight calls finish (the pool keeps running so that
  // they can) or are cancelled after the grace period.
  server->Shutdown(std::chrono::system_clock::now() +
                   std::chrono::milliseconds(static_cast<int64_t>(grace_s * 1000)));
  server->Wait();
  replication.reset();
  large_pool.Shutdown();
  pool.Shutdown();
  server.reset();
  // Views changed while serving (their snapshot is gone with the change):
  // save what is prepared now, so that the next start reads it back.
  // Nothing writes any more, so the key and the models agree.
  if (auto key = mugshot::server::PreparedKey(*db, config.defaults.descriptors);
      key.ok() && (!prepared_key.ok() || *key != *prepared_key) &&
      models.size() > 0) {
    (void)mugshot::server::SavePrepared(*db, models, *key);
  }
  db.reset();
  spdlog::info("shut down cleanly");
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    return Run(argc, argv);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "mugshotd: fatal: %s\n", e.what());
    return 1;
  }
}
