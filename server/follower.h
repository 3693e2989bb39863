// The replica side of read replication (mugshotd --replica-of HOST:PORT).
//
// A follower thread calls the writer's WatchViews with after_seq = the last
// seq applied to the local database, and applies each change to the local
// SQLite file (Database::ApplyChange: the writer's view ids and seqs, one
// transaction per change, re-applying is a no-op) and then to the ModelSet,
// both under the service's write mutex, so Classify and ListObjects always
// see a state the writer had (monotonic: never older than before).
//
// Safety checks, each a FAILED_PRECONDITION that stops applying (the replica
// keeps serving what it has and retries at the longest backoff):
// - the writer's descriptor settings (the first Heartbeat, and the writer
//   checks ours too) must equal this server's, or the copied descriptors
//   would not be comparable with the ones Classify computes here;
// - the writer's database id must equal the one recorded locally; an empty
//   local database adopts it on first contact; a local database with views
//   but no id was not made by following and is refused.
//
// When the stream fails (writer down, restarted, network) the follower
// reconnects with exponential backoff (100 ms doubling to max_backoff) and
// resumes from its applied seq. A stream silent for stall_timeout (the
// writer heartbeats every second) is cancelled and retried.
//
// Ownership: db, models and write_mu are borrowed and must outlive the
// follower. Thread-safe; Start once, Stop (idempotent) before the borrowed
// objects go.
#pragma once

#include <grpcpp/grpcpp.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <thread>

#include "mugshot/core/classifier.h"
#include "mugshot/core/status.h"
#include "mugshot/db/database.h"
#include "mugshot/v1/mugshot.grpc.pb.h"

namespace mugshot::server {

class Follower {
 public:
  struct Options {
    std::string writer;               // HOST:PORT
    std::string descriptor_settings;  // this server's fingerprint
    uint64_t max_message_bytes = 64ull << 20;
    // Sent as `authorization: Bearer <token>` when non-empty.
    std::string token;
    // When non-empty, re-read (ReadReplicaToken) before every connection
    // attempt, so a token rotated on the writer is picked up by updating
    // this file, without restarting the replica; an unreadable or empty
    // file keeps the token last read (logged).
    std::string token_file;
    std::chrono::milliseconds max_backoff{5000};
    std::chrono::milliseconds stall_timeout{10000};
    // Called after each applied change (e.g. ReplicationHub::Notify, so a
    // replica can itself be followed).
    std::function<void()> on_applied;
    // Channel credentials for the writer; null means plaintext.
    std::shared_ptr<grpc::ChannelCredentials> credentials;
  };

  Follower(db::Database* db, ModelSet* models, std::mutex* write_mu,
           Options options);
  ~Follower();  // Stop()
  Follower(const Follower&) = delete;
  Follower& operator=(const Follower&) = delete;

  // kInternal/kDataLoss from reading the local applied seq.
  Status Start();
  // Cancels the stream and joins the threads.
  void Stop();

  void FillStatus(v1::ReplicaStatus* out) const;

 private:
  void Run();
  void Watchdog();
  // Returns the status that ended the stream.
  Status FollowOnce(v1::Mugshot::Stub& stub, bool* made_contact);
  Status CheckIdentity(const v1::Heartbeat& hb);
  Status Apply(const v1::ViewChange& msg);
  bool SleepFor(std::chrono::milliseconds d);  // false when stopping

  db::Database* const db_;
  ModelSet* const models_;
  std::mutex* const write_mu_;
  const Options options_;
  // The bearer token in use (options_.token, then what options_.token_file
  // says); read and written by the following thread only (FollowOnce).
  std::string token_;

  mutable std::mutex mu_;
  std::condition_variable cv_;
  bool stopping_ = false;                // guarded by mu_
  grpc::ClientContext* call_ = nullptr;  // guarded by mu_
  bool connected_ = false;               // guarded by mu_
  std::string last_error_;               // guarded by mu_
  bool identity_checked_ = false;        // follower thread only
  std::atomic<int64_t> applied_seq_{0};
  std::atomic<int64_t> writer_seq_{0};
  std::atomic<int64_t> last_contact_ms_{0};  // steady clock; 0 = never
  std::thread thread_;
  std::thread watchdog_;
};

class MugshotService;
class ReplicationHub;

// mugshotd's replication wiring: a ReplicationHub on every server (so a
// replica can be followed too) and, with --replica-of, a Follower.
// Destroy after Server::Wait() and before the database.
class Replication {
 public:
  Replication();
  ~Replication();  // BeginShutdown, then joins
  // Starts the follower, if any (after the server listens).
  void StartFollowing();
  // Stops following and ends every WatchViews stream; before
  // Server::Shutdown().
  void BeginShutdown();

  std::unique_ptr<ReplicationHub> hub;
  std::unique_ptr<Follower> follower;
};

// How a replica reaches a writer that runs TLS (PEM file paths; all empty:
// plaintext). ca verifies the writer (empty with cert/key: system roots);
// cert + key are the replica's client certificate for a writer with
// --tls-ca (mutual TLS).
struct ReplicaTls {
  std::string ca, cert, key;
  bool enabled() const { return !ca.empty() || !cert.empty(); }
};

// The replica's bearer token: the first non-empty line of `path`, trailing
// blanks trimmed. kInvalidArgument for an unreadable file or one without a
// token.
StatusOr<std::string> ReadReplicaToken(const std::string& path);

// Reads the writer's database id (creating it) or, on a replica, the token
// file and TLS files; creates the hub and follower and registers them with
// the service. kInvalidArgument for an unreadable or empty token file or an
// unreadable or incomplete set of TLS files.
StatusOr<std::unique_ptr<Replication>> SetUpReplication(
    db::Database* db, ModelSet* models, MugshotService* service,
    const std::string& descriptor_settings, uint64_t max_message_bytes,
    const std::string& replica_of, const std::string& replica_token_file,
    const ReplicaTls& replica_tls = {});

}  // namespace mugshot::server
