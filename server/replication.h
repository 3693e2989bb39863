// The writer side of read replication: the WatchViews stream.
//
// Every view insert and delete is logged in the database's change log
// (db::Change, table `changes`) in the same transaction. A WatchViews call
// sends the log after the follower's after_seq, oldest first, in batches
// read from the database, and then each change as it is committed. The
// service calls Notify() after each committed write, so a change reaches
// idle streams at once; the log is also re-read about once a second, which
// covers writes by other processes sharing the database file. Every stream
// starts with a Heartbeat (latest seq, descriptor settings, database id) and
// gets one about once a second while it has nothing else to send, so a
// follower knows its lag and notices a dead writer.
//
// Threading: one hub thread reads the database and starts every write; gRPC
// threads only record completions and cancellations and wake it, so no
// SQLite work runs on gRPC's threads and one slow replica never blocks a
// writer (each stream has at most one message in flight, plus its current
// batch of at most Options::batch changes).
//
// Ownership and lifetime: db is borrowed. Create the hub before the
// grpc::Server that serves its streams; call BeginShutdown() before
// Server::Shutdown() (open streams then end with UNAVAILABLE instead of
// holding the shutdown for its whole grace period) and Join() after
// Server::Wait(), before the database is closed. Thread-safe.
#pragma once

#include <grpcpp/grpcpp.h>

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "mugshot/core/status.h"
#include "mugshot/db/database.h"
#include "mugshot/v1/mugshot.grpc.pb.h"

namespace mugshot::server {

// Settings key of the database's random identity (hex), made by the writer
// on its first start and copied by a replica from the writer it follows.
inline constexpr const char* kDatabaseIdKey = "database_id";

// Reads the database id, creating one (128 random bits) when absent.
StatusOr<std::string> EnsureDatabaseId(db::Database& db);

// Wire form of one change log entry; an add whose view is gone becomes
// AddedView{superseded = true}.
v1::ViewChange ChangeToProto(const db::Change& change);
// The inverse; kInvalidArgument for a heartbeat, a missing oneof or
// impossible values (seq 0, view id <= 0, bad descriptor lengths are left to
// Database::ApplyChange).
StatusOr<db::Change> ChangeFromProto(const v1::ViewChange& msg);

class ReplicationHub {
 public:
  struct Options {
    std::chrono::milliseconds heartbeat{1000};
    // Fallback re-read of the log's latest seq (other processes' writes).
    std::chrono::milliseconds poll{1000};
    int batch = 64;  // changes read from the database per step
  };

  ReplicationHub(db::Database* db, std::string descriptor_settings,
                 std::string database_id, Options options);
  ReplicationHub(db::Database* db, std::string descriptor_settings,
                 std::string database_id)
      : ReplicationHub(db, std::move(descriptor_settings),
                       std::move(database_id), Options()) {}
  ~ReplicationHub();  // BeginShutdown() + Join()
  ReplicationHub(const ReplicationHub&) = delete;
  ReplicationHub& operator=(const ReplicationHub&) = delete;

  // A write was committed: wake the streams.
  void Notify();
  // Ends every stream with UNAVAILABLE and refuses new ones.
  void BeginShutdown();
  // Waits for the hub thread, which exits once shutting down and no stream
  // is left; call after Server::Wait().
  void Join();

  // The reactor for one WatchViews call (FAILED_PRECONDITION at once when
  // the request's descriptor_settings differ from ours).
  grpc::ServerWriteReactor<v1::ViewChange>* Watch(
      grpc::CallbackServerContext* ctx, const v1::WatchViewsRequest& request);

  std::size_t streams() const;

 private:
  class Watcher;
  void Run();
  // One step for one stream; hub thread only.
  void Step(Watcher* w, int64_t latest);
  v1::ViewChange MakeHeartbeat(int64_t latest) const;

  db::Database* const db_;
  const std::string descriptor_settings_;
  // Empty on a replica until it adopts its writer's id; re-read then.
  std::string database_id_;  // hub thread only
  const Options options_;

  mutable std::mutex mu_;
  std::condition_variable cv_;
  bool wake_ = false;               // guarded by mu_
  bool notified_ = false;           // guarded by mu_: re-read the latest seq
  bool shutdown_ = false;           // guarded by mu_
  std::vector<Watcher*> watchers_;  // guarded by mu_; not yet finished
  std::thread thread_;
};

}  // namespace mugshot::server
