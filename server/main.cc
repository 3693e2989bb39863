// mugshotd: the mugshot recognition server. See `mugshotd --help`.
// Its life in four steps: the flags, start-up (access settings, database,
// models, service, replication, the listening port), serving until SIGTERM
// or SIGINT (SIGHUP reloads the tokens), and the shutdown that lets
// in-flight calls finish.
#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/grpcpp.h>
#include <grpcpp/health_check_service_interface.h>
#include <signal.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <system_error>
#include <thread>

#include "access.h"
#include "follower.h"
#include "health_watch.h"
#include "mugshot/core/classifier.h"
#include "mugshot/db/database.h"
#include "mugshot/wire/address.h"
#include "replication.h"
#include "service.h"
#include "startup.h"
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

constexpr const char* kAbout =
    "mugshotd - the mugshot 3D object recognition server (gRPC, "
    "mugshot.v1.Mugshot).\n"
    "Serves grpc.health.v1 and server reflection. Logs go to stderr; the "
    "only stdout line is\n  mugshotd listening on HOST:PORT\n"
    "printed once the port is bound (use --listen 127.0.0.1:0 for a free "
    "port). SIGTERM/SIGINT shut down gracefully: in-flight requests finish "
    "(up to --shutdown-grace-s), then the database is closed.";

// mugshotd's command line (AddFlags); the defaults are those --help shows.
struct Flags {
  // --db: the SQLite model database.
  std::string db_path = DefaultDbPath();
  // --listen: HOST:PORT, port 0 for a free one.
  std::string listen = "127.0.0.1:50051";
  // --workers: threads of the main pool.
  unsigned workers = std::max(1u, std::thread::hardware_concurrency());
  // --queue-limit: requests waiting for a worker before RESOURCE_EXHAUSTED.
  std::size_t queue_limit = 64;
  // --max-message-mb: largest request or response, in MiB.
  unsigned max_message_mb = 64;
  // --reindex: recompute every view's descriptors before serving.
  bool reindex = false;
  // --log-level: an spdlog level name.
  std::string log_level = "info";
  // --shutdown-grace-s: seconds in-flight calls get at shutdown.
  double grace_s = 10.0;
  // --replica-of: the writer's HOST:PORT; empty on a writer.
  std::string replica_of;
  // --replica-token-file: the bearer token a replica sends its writer.
  std::string replica_token_file;
  // --replica-tls-ca, --replica-tls-cert, --replica-tls-key.
  mugshot::server::ReplicaTls replica_tls;
  // --tls-cert, --tls-key, --tls-ca and --auth-token-file.
  mugshot::server::AccessFlags access;
};

// Registers every flag of mugshotd, and --version, on app; flags must
// outlive parsing.
void AddFlags(CLI::App& app, Flags* flags) {
  app.add_option("--db", flags->db_path,
                 "SQLite model database; created with its folders if missing "
                 "(default $XDG_DATA_HOME/mugshot/mugshot.db, else "
                 "~/.local/share/mugshot/mugshot.db)")
      ->capture_default_str();
  app.add_option("--listen", flags->listen,
                 "HOST:PORT to listen on; port 0 picks a free port (given "
                 "twice, the last wins)")
      ->capture_default_str()
      ->take_last()
      ->check([](const std::string& a) {
        const mugshot::Status s = mugshot::wire::ValidateAddress(a);
        return s.ok() ? std::string() : s.message();
      });
  app.add_option("--workers", flags->workers,
                 "worker threads doing the recognition and database work "
                 "(default: hardware threads)")
      ->capture_default_str()
      ->check(CLI::Range(1u, 1024u));
  app.add_option("--queue-limit", flags->queue_limit,
                 "requests waiting for a worker beyond which new ones get "
                 "RESOURCE_EXHAUSTED")
      ->capture_default_str()
      ->check(CLI::Range(static_cast<std::size_t>(1),
                         static_cast<std::size_t>(100000)));
  app.add_option("--max-message-mb", flags->max_message_mb,
                 "largest request or response in MiB; larger ones get "
                 "RESOURCE_EXHAUSTED. The default fits the largest legal "
                 "frame (4096x3072 depth + colour)")
      ->capture_default_str()
      ->check(CLI::Range(1u, 2047u));
  app.add_flag("--reindex", flags->reindex,
               "recompute every view's descriptors from its stored cluster "
               "(needed when the descriptor settings changed), then serve");
  app.add_option("--log-level", flags->log_level,
                 "trace, debug, info, warn, error, critical or off")
      ->capture_default_str()
      ->check(CLI::IsMember(
          {"trace", "debug", "info", "warn", "error", "critical", "off"}));
  app.add_option("--shutdown-grace-s", flags->grace_s,
                 "seconds in-flight requests get to finish at shutdown "
                 "before they are cancelled")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 3600.0));
  app.add_option("--replica-of", flags->replica_of,
                 "run as a read replica of the writer at HOST:PORT: follow "
                 "its WatchViews stream into --db (which must be empty or a "
                 "copy made by following the same writer), serve Classify, "
                 "ListObjects and GetInfo, refuse writes with "
                 "FAILED_PRECONDITION (docs/DEPLOY.md, Read replicas)");
  app.add_option("--replica-token-file", flags->replica_token_file,
                 "file whose first line is the bearer token (role read) the "
                 "replica sends to a writer that runs --auth-token-file; "
                 "re-read at every reconnect (token rotation)");
  app.add_option("--replica-tls-ca", flags->replica_tls.ca,
                 "PEM CA that verifies a writer running TLS (turns on TLS "
                 "towards the writer)");
  app.add_option("--replica-tls-cert", flags->replica_tls.cert,
                 "PEM client certificate for a writer that runs mutual TLS "
                 "(--tls-ca); with --replica-tls-key");
  app.add_option("--replica-tls-key", flags->replica_tls.key,
                 "PEM key of --replica-tls-cert");
  mugshot::server::AddAccessFlags(app, &flags->access);
  app.set_version_flag("--version", MUGSHOT_VERSION);
}

// Blocks the shutdown signals (and SIGHUP, which reloads --auth-token-file)
// in the calling thread. Called before any thread exists, so that every
// thread inherits the mask and only ServeUntilSignal's sigwait receives
// them.
sigset_t BlockShutdownSignals() {
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGTERM);
  sigaddset(&signals, SIGHUP);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);
  return signals;
}

// Everything mugshotd serves with, set by Start in the order of the members
// (each needs the ones above it). Shutdown takes it apart in the order that
// lets in-flight calls finish; what it leaves, and what a failed Start
// built, is destroyed in the reverse order of the members. Used by main's
// thread only.
struct Daemon {
  mugshot::server::AccessSettings access;
  std::unique_ptr<mugshot::db::Database> db;
  mugshot::server::ServiceConfig config;
  mugshot::ModelSet models;
  // The views' PreparedKey at start-up (nullopt: unreadable).
  std::optional<std::string> prepared_key;
  std::unique_ptr<mugshot::server::ThreadPool> pool;
  std::unique_ptr<mugshot::server::ThreadPool> large_pool;
  std::unique_ptr<mugshot::server::MugshotService> service;
  std::unique_ptr<mugshot::server::Replication> replication;
  int port = 0;  // the bound port, once listening
  std::unique_ptr<grpc::Server> server;
  std::unique_ptr<mugshot::server::HealthWatch> health_watch;
};

// Opens --db, creating its folders first. Null (logged) on failure.
std::unique_ptr<mugshot::db::Database> OpenDatabase(
    const std::string& db_path) {
  std::error_code ec;
  const fs::path parent = fs::path(db_path).parent_path();
  if (!parent.empty() && db_path != ":memory:") {
    fs::create_directories(parent, ec);
    if (ec) {
      spdlog::error("cannot create {}: {}", parent.string(), ec.message());
      return nullptr;
    }
  }
  auto db_or = mugshot::db::Database::Open(db_path);
  if (!db_or.ok()) {
    spdlog::error("cannot open database {}: {}", db_path,
                  db_or.status().ToString());
    return nullptr;
  }
  return std::move(db_or).value();
}

// The service's settings from the flags and the loaded access settings.
mugshot::server::ServiceConfig MakeConfig(
    const Flags& flags, const mugshot::server::AccessSettings& access) {
  mugshot::server::ServiceConfig config;
  config.version = MUGSHOT_VERSION;
  config.max_message_bytes = static_cast<uint64_t>(flags.max_message_mb) << 20;
  if (access.authorizer) {
    config.authorizer =
        std::make_shared<mugshot::server::AuthorizerSlot>(access.authorizer);
  }
  config.replica_of = flags.replica_of;
  return config;
}

// Binds the port with the service registered, prints the stdout line,
// starts following the writer (on a replica) and the health watch, and logs
// that the server serves. False (logged) when the port cannot be bound.
bool Listen(const Flags& flags, Daemon* d) {
  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  builder.AddListeningPort(flags.listen, d->access.credentials, &d->port);
  builder.SetMaxReceiveMessageSize(
      static_cast<int>(d->config.max_message_bytes));
  builder.SetMaxSendMessageSize(static_cast<int>(d->config.max_message_bytes));
  builder.RegisterService(d->service.get());
  d->server = builder.BuildAndStart();
  if (!d->server || d->port == 0) {
    spdlog::error("cannot listen on {}", flags.listen);
    return false;
  }
  std::printf("mugshotd listening on %s:%d\n", HostOf(flags.listen).c_str(),
              d->port);
  std::fflush(stdout);
  mugshot::server::LogAccess(d->access);
  mugshot::server::WarnIfExposed(HostOf(flags.listen), d->access);
  d->replication->StartFollowing();
  d->health_watch = std::make_unique<mugshot::server::HealthWatch>(
      d->pool.get(), d->server.get(), std::chrono::seconds(2),
      std::chrono::milliseconds(500));
  spdlog::info(
      "mugshotd {} serving on {}:{} ({} workers and {} for large "
      "frames, queue limit {}, max message {} MiB)",
      MUGSHOT_VERSION, HostOf(flags.listen), d->port, d->pool->workers(),
      d->large_pool->workers(), flags.queue_limit, flags.max_message_mb);
  return true;
}

// Start-up, each step logged on failure; false means exit 1.
bool Start(const Flags& flags, Daemon* d) {
  // Before the database: a bad certificate or token file fails fast, and
  // nothing ever listens with weaker settings than asked for. After the
  // signal mask: creating credentials starts gRPC's threads.
  auto access_or = mugshot::server::LoadAccess(flags.access);
  if (!access_or.ok()) {
    spdlog::error("refusing to start: {}", access_or.status().message());
    return false;
  }
  d->access = std::move(access_or).value();
  d->db = OpenDatabase(flags.db_path);
  if (!d->db) return false;
  d->config = MakeConfig(flags, d->access);
  const mugshot::Status s = mugshot::server::StartModels(
      *d->db, d->config.defaults.descriptors, d->config.defaults.classify,
      flags.reindex, d->models, &d->prepared_key);
  if (!s.ok()) {
    spdlog::error("refusing to start: {}", s.ToString());
    return false;
  }

  d->pool = std::make_unique<mugshot::server::ThreadPool>(flags.workers,
                                                          flags.queue_limit);
  // Classify calls on more than twice a VGA frame's points run here, on one
  // worker fewer than the main pool (at least one), so that they can never
  // take every worker from ordinary frames.
  d->large_pool = std::make_unique<mugshot::server::ThreadPool>(
      flags.workers > 1 ? flags.workers - 1 : 1, flags.queue_limit);
  d->service = std::make_unique<mugshot::server::MugshotService>(
      d->db.get(), &d->models, d->pool.get(), d->config, d->large_pool.get());

  // Replication: every server streams its change log (WatchViews); a
  // replica also follows its writer. See replication.h and follower.h.
  auto replication_or = mugshot::server::SetUpReplication(
      d->db.get(), &d->models, d->service.get(),
      d->config.defaults.descriptors.Fingerprint(), d->config.max_message_bytes,
      flags.replica_of, flags.replica_token_file, flags.replica_tls);
  if (!replication_or.ok()) {
    spdlog::error("refusing to start: {}", replication_or.status().ToString());
    return false;
  }
  d->replication = std::move(replication_or).value();
  return Listen(flags, d);
}

// Waits for SIGTERM or SIGINT and returns it. SIGHUP meanwhile reloads
// token_file into authorizer (null: no --auth-token-file).
int ServeUntilSignal(const sigset_t& signals, const std::string& token_file,
                     mugshot::server::AuthorizerSlot* authorizer) {
  int sig = 0;
  for (;;) {
    sigwait(&signals, &sig);
    if (sig != SIGHUP) break;
    // Token rotation without a restart. A file that does not parse keeps
    // the tokens in force: a typo must not lock every client out.
    if (!authorizer) {
      spdlog::warn("SIGHUP: no --auth-token-file to reload");
      continue;
    }
    auto reloaded = mugshot::server::Authorizer::FromFile(token_file);
    if (!reloaded.ok()) {
      spdlog::error("SIGHUP: kept the previous tokens: {}",
                    reloaded.status().message());
      continue;
    }
    auto tokens = std::make_shared<const mugshot::server::Authorizer>(
        std::move(reloaded).value());
    spdlog::info("SIGHUP: reloaded {}: {} read, {} write tokens", token_file,
                 tokens->read_tokens(), tokens->write_tokens());
    authorizer->Set(std::move(tokens));
  }
  return sig;
}

// Stops taking calls, lets the running ones finish (or cancels them after
// --shutdown-grace-s), saves the prepared models if the views changed, and
// closes the database.
void Shutdown(int sig, const Flags& flags, Daemon* d) {
  spdlog::info("signal {} received: shutting down", sig);
  d->health_watch->Stop();
  d->replication->BeginShutdown();  // ends the never-ending WatchViews streams
  // Stop accepting; in-flight calls finish (the pool keeps running so that
  // they can) or are cancelled after the grace period.
  d->server->Shutdown(
      std::chrono::system_clock::now() +
      std::chrono::milliseconds(static_cast<int64_t>(flags.grace_s * 1000)));
  d->server->Wait();
  d->replication.reset();
  d->large_pool->Shutdown();
  d->pool->Shutdown();
  d->server.reset();
  // Nothing writes any more, so the key and the models agree.
  mugshot::server::SaveChangedPrepared(
      *d->db, d->models, d->config.defaults.descriptors, d->prepared_key);
  d->db.reset();
  spdlog::info("shut down cleanly");
}

int Run(int argc, char** argv) {
  CLI::App app{kAbout};
  Flags flags;
  AddFlags(app, &flags);
  CLI11_PARSE(app, argc, argv);

  auto logger = spdlog::stderr_color_mt("mugshotd");
  spdlog::set_default_logger(logger);
  spdlog::set_level(spdlog::level::from_str(flags.log_level));
  const sigset_t signals = BlockShutdownSignals();

  Daemon daemon;
  if (!Start(flags, &daemon)) return 1;
  const int sig = ServeUntilSignal(signals, flags.access.token_file,
                                   daemon.config.authorizer.get());
  Shutdown(sig, flags, &daemon);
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
