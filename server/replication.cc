#include "replication.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cstdio>
#include <deque>
#include <random>
#include <utility>

#include "auth.h"
#include "convert.h"
#include "service.h"
#include "status_util.h"

namespace mugshot::server {
namespace {

using Clock = std::chrono::steady_clock;

// The longest the hub sleeps: heartbeats and the fallback poll are checked
// this often. Changes committed through this process wake it at once.
constexpr std::chrono::milliseconds kMaxSleep{250};

}  // namespace

StatusOr<std::string> EnsureDatabaseId(db::Database& db) {
  MUGSHOT_ASSIGN_OR_RETURN(std::optional<std::string> id,
                           db.GetSetting(kDatabaseIdKey));
  if (id.has_value() && !id->empty()) return *id;
  std::random_device rd;  // an identity, not an experiment: no fixed seed
  char buf[33];
  std::snprintf(buf, sizeof buf, "%08x%08x%08x%08x", rd(), rd(), rd(), rd());
  MUGSHOT_RETURN_IF_ERROR(db.PutSetting(kDatabaseIdKey, buf));
  return std::string(buf);
}

v1::ViewChange ChangeToProto(const db::Change& c) {
  v1::ViewChange out;
  out.set_seq(static_cast<uint64_t>(c.seq));
  if (c.kind == db::Change::Kind::kDeleteView) {
    v1::DeletedView* d = out.mutable_deleted();
    d->set_view_id(c.view_id);
    d->set_object(c.object);
    return out;
  }
  v1::AddedView* a = out.mutable_added();
  a->set_view_id(c.view_id);
  a->set_object(c.object);
  if (!c.view.has_value()) {
    a->set_superseded(true);
    return out;
  }
  const db::StoredView& v = *c.view;
  a->set_content_hash(v.content_hash);
  a->mutable_vfh()->Add(v.descriptor.vfh.begin(), v.descriptor.vfh.end());
  a->mutable_color()->Add(v.descriptor.color.begin(), v.descriptor.color.end());
  ToProto(v.descriptor.geometry, a->mutable_geometry());
  a->set_range_m(v.descriptor.range_m);
  a->set_num_points(v.descriptor.num_points);
  a->set_cluster(v.cluster_blob);
  a->set_cluster_points(v.cluster_points);
  a->set_cluster_quantum_m(v.cluster_quantum_m);
  a->mutable_plane()->Add(v.plane.begin(), v.plane.end());
  for (const auto& [k, val] : v.metadata) (*a->mutable_metadata())[k] = val;
  a->set_created_unix_ms(v.created_unix_ms);
  return out;
}

StatusOr<db::Change> ChangeFromProto(const v1::ViewChange& msg) {
  db::Change c;
  if (msg.seq() == 0 || msg.seq() > static_cast<uint64_t>(INT64_MAX)) {
    return InvalidArgumentError("change has seq " + std::to_string(msg.seq()));
  }
  c.seq = static_cast<int64_t>(msg.seq());
  if (msg.has_deleted()) {
    c.kind = db::Change::Kind::kDeleteView;
    c.view_id = msg.deleted().view_id();
    c.object = msg.deleted().object();
  } else if (msg.has_added()) {
    const v1::AddedView& a = msg.added();
    c.kind = db::Change::Kind::kAddView;
    c.view_id = a.view_id();
    c.object = a.object();
    if (!a.superseded()) {
      db::StoredView v;
      v.id = a.view_id();
      v.object = a.object();
      v.content_hash = a.content_hash();
      v.descriptor.vfh.assign(a.vfh().begin(), a.vfh().end());
      v.descriptor.color.assign(a.color().begin(), a.color().end());
      v.descriptor.geometry = {a.geometry().height_m(), a.geometry().major_m(),
                               a.geometry().minor_m(),
                               a.geometry().plane_known()};
      v.descriptor.range_m = a.range_m();
      v.descriptor.num_points = a.num_points();
      v.cluster_blob = a.cluster();
      v.cluster_points = a.cluster_points();
      v.cluster_quantum_m = a.cluster_quantum_m();
      v.plane.assign(a.plane().begin(), a.plane().end());
      for (const auto& [k, val] : a.metadata()) v.metadata[k] = val;
      v.created_unix_ms = a.created_unix_ms();
      c.view = std::move(v);
    }
  } else {
    return InvalidArgumentError("change " + std::to_string(msg.seq()) +
                                " carries neither an add nor a delete");
  }
  if (c.view_id <= 0) {
    return InvalidArgumentError("change " + std::to_string(c.seq) +
                                " has view id " + std::to_string(c.view_id));
  }
  return c;
}

// ----------------------------------------------------------------- Watcher

// One WatchViews stream. Fields marked (mu) are guarded by the hub's mutex;
// the rest belong to the hub thread. gRPC may destroy the watcher (OnDone)
// only after the hub thread has called Finish, and the hub forgets it
// before doing so.
class ReplicationHub::Watcher final
    : public grpc::ServerWriteReactor<v1::ViewChange> {
 public:
  Watcher(ReplicationHub* hub, std::string peer, int64_t after_seq)
      : hub_(hub), peer_(std::move(peer)), queued_seq_(after_seq) {}

  void OnWriteDone(bool ok) override {
    std::lock_guard<std::mutex> lock(hub_->mu_);
    writing_ = false;
    if (!ok) broken_ = true;  // the client went away
    hub_->wake_ = true;
    hub_->cv_.notify_one();
  }
  void OnCancel() override {
    std::lock_guard<std::mutex> lock(hub_->mu_);
    broken_ = true;
    hub_->wake_ = true;
    hub_->cv_.notify_one();
  }
  void OnDone() override {
    spdlog::info("WatchViews peer={} ended after seq {}", peer_, queued_seq_);
    delete this;
  }

  ReplicationHub* const hub_;
  const std::string peer_;
  bool writing_ = false;  // (mu)
  bool broken_ = false;   // (mu)
  bool hello_sent_ = false;
  int64_t queued_seq_;  // highest seq read into pending_ (or sent)
  std::deque<v1::ViewChange> pending_;
  v1::ViewChange current_;  // the message in flight; alive until written
  Clock::time_point last_write_{};
};

// -------------------------------------------------------------------- hub

ReplicationHub::ReplicationHub(db::Database* db,
                               std::string descriptor_settings,
                               std::string database_id, Options options)
    : db_(db),
      descriptor_settings_(std::move(descriptor_settings)),
      database_id_(std::move(database_id)),
      options_(options) {
  thread_ = std::thread([this] { Run(); });
}

ReplicationHub::~ReplicationHub() {
  BeginShutdown();
  Join();
}

void ReplicationHub::Notify() {
  std::lock_guard<std::mutex> lock(mu_);
  notified_ = true;
  wake_ = true;
  cv_.notify_one();
}

void ReplicationHub::BeginShutdown() {
  std::lock_guard<std::mutex> lock(mu_);
  shutdown_ = true;
  wake_ = true;
  cv_.notify_one();
}

void ReplicationHub::Join() {
  if (thread_.joinable()) thread_.join();
}

std::size_t ReplicationHub::streams() const {
  std::lock_guard<std::mutex> lock(mu_);
  return watchers_.size();
}

grpc::ServerWriteReactor<v1::ViewChange>* ReplicationHub::Watch(
    grpc::CallbackServerContext* ctx, const v1::WatchViewsRequest& request) {
  using Refused =
      internal::FinishedReactor<grpc::ServerWriteReactor<v1::ViewChange>>;
  if (!request.descriptor_settings().empty() &&
      request.descriptor_settings() != descriptor_settings_) {
    spdlog::warn("WatchViews peer={}: refused, descriptor settings differ",
                 ctx->peer());
    return new Refused(grpc::Status(grpc::StatusCode::FAILED_PRECONDITION,
                                    "descriptor settings differ: writer " +
                                        descriptor_settings_ + ", replica " +
                                        request.descriptor_settings() +
                                        "; run both with the same settings"));
  }
  if (request.after_seq() > static_cast<uint64_t>(INT64_MAX)) {
    return new Refused(grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                                    "after_seq is out of range"));
  }
  std::lock_guard<std::mutex> lock(mu_);
  if (shutdown_) {
    return new Refused(
        grpc::Status(grpc::StatusCode::UNAVAILABLE, "server is shutting down"));
  }
  auto* w =
      new Watcher(this, ctx->peer(), static_cast<int64_t>(request.after_seq()));
  spdlog::info("WatchViews peer={} after_seq={}", w->peer_,
               request.after_seq());
  watchers_.push_back(w);
  notified_ = true;
  wake_ = true;
  cv_.notify_one();
  return w;
}

v1::ViewChange ReplicationHub::MakeHeartbeat(int64_t latest) const {
  v1::ViewChange hb;
  v1::Heartbeat* h = hb.mutable_heartbeat();
  h->set_latest_seq(static_cast<uint64_t>(std::max<int64_t>(0, latest)));
  h->set_descriptor_settings(descriptor_settings_);
  h->set_database_id(database_id_);
  return hb;
}

void ReplicationHub::Run() {
  int64_t latest = 0;
  Clock::time_point next_poll{};
  for (;;) {
    std::vector<Watcher*> watchers;
    bool refresh = false;
    {
      std::unique_lock<std::mutex> lock(mu_);
      cv_.wait_for(lock, kMaxSleep, [this] { return wake_; });
      wake_ = false;
      if (shutdown_ && watchers_.empty()) return;
      if (watchers_.empty()) continue;
      watchers = watchers_;
      refresh = notified_ || Clock::now() >= next_poll;
      notified_ = false;
    }
    if (refresh) {
      auto seq = db_->LatestSeq();
      if (seq.ok()) {
        latest = *seq;
      } else {
        spdlog::warn("WatchViews: cannot read the change log: {}",
                     seq.status().ToString());
      }
      next_poll = Clock::now() + options_.poll;
      if (database_id_.empty()) {
        auto id = db_->GetSetting(kDatabaseIdKey);
        if (id.ok() && id->has_value()) database_id_ = **id;
      }
    }
    for (Watcher* w : watchers) Step(w, latest);
  }
}

void ReplicationHub::Step(Watcher* w, int64_t latest) {
  std::optional<grpc::Status> end;
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (w->writing_) return;
    if (w->broken_) {
      end = grpc::Status(grpc::StatusCode::CANCELLED, "stream cancelled");
    } else if (shutdown_) {
      end = grpc::Status(grpc::StatusCode::UNAVAILABLE,
                         "server is shutting down");
    }
    if (end) watchers_.erase(std::find(watchers_.begin(), watchers_.end(), w));
  }
  if (end) {
    w->Finish(*end);  // w may be gone from here on
    return;
  }
  if (w->pending_.empty() && w->queued_seq_ < latest && w->hello_sent_) {
    auto changes = db_->ChangesSince(w->queued_seq_, options_.batch);
    if (!changes.ok()) {
      spdlog::error("WatchViews peer={}: {}", w->peer_,
                    changes.status().ToString());
      {
        std::lock_guard<std::mutex> lock(mu_);
        watchers_.erase(std::find(watchers_.begin(), watchers_.end(), w));
      }
      w->Finish(ToGrpcStatus(changes.status()));
      return;
    }
    for (const db::Change& c : *changes) {
      w->pending_.push_back(ChangeToProto(c));
      w->queued_seq_ = c.seq;
    }
  }
  const Clock::time_point now = Clock::now();
  if (!w->hello_sent_) {
    w->current_ = MakeHeartbeat(latest);
    w->hello_sent_ = true;
  } else if (!w->pending_.empty()) {
    w->current_ = std::move(w->pending_.front());
    w->pending_.pop_front();
  } else if (now - w->last_write_ >= options_.heartbeat) {
    w->current_ = MakeHeartbeat(std::max(latest, w->queued_seq_));
  } else {
    return;
  }
  w->last_write_ = now;
  {
    std::lock_guard<std::mutex> lock(mu_);
    w->writing_ = true;
  }
  w->StartWrite(&w->current_);
  // When the client is quick, more work is ready now: come back without
  // waiting for the next wake-up.
  std::lock_guard<std::mutex> lock(mu_);
  wake_ = true;
}

// ------------------------------------------------ MugshotService pieces

grpc::ServerWriteReactor<v1::ViewChange>* MugshotService::WatchViews(
    grpc::CallbackServerContext* ctx, const v1::WatchViewsRequest* request) {
  if (auto denied = CheckAccess(config_.authorizer.get(), ctx, Access::kRead,
                                "WatchViews")) {
    return denied;
  }
  if (hub_ == nullptr) {
    return new internal::FinishedReactor<
        grpc::ServerWriteReactor<v1::ViewChange>>(
        grpc::Status(grpc::StatusCode::UNIMPLEMENTED,
                     "this server does not stream changes"));
  }
  return hub_->Watch(ctx, *request);
}

void MugshotService::SetReplication(
    ReplicationHub* hub,
    std::function<void(v1::ReplicaStatus*)> replica_status) {
  hub_ = hub;
  replica_status_ = std::move(replica_status);
}

Status MugshotService::RefuseWriteOnReplica() const {
  if (config_.replica_of.empty()) return OkStatus();
  return FailedPreconditionError("read replica of " + config_.replica_of +
                                 "; send writes to the writer");
}

grpc::ServerReadReactor<grpc::ByteBuffer>* MugshotService::RefusedAddViews()
    const {
  return new internal::FinishedReactor<
      grpc::ServerReadReactor<grpc::ByteBuffer>>(
      ToGrpcStatus(RefuseWriteOnReplica()));
}

void MugshotService::NotifyReplicas() {
  if (hub_ != nullptr) hub_->Notify();
}

Status MugshotService::FillReplicationInfo(v1::GetInfoResponse* out) {
  MUGSHOT_ASSIGN_OR_RETURN(int64_t seq, db_->LatestSeq());
  out->set_change_seq(static_cast<uint64_t>(seq));
  if (replica_status_) replica_status_(out->mutable_replica());
  return OkStatus();
}

}  // namespace mugshot::server
