// The mugshot.v1.Mugshot gRPC service on the callback API.
//
// Handlers run on gRPC's threads and only validate and enqueue: all decoding,
// PCL and SQLite work happens on the bounded ThreadPool, whose refusal is
// RESOURCE_EXHAUSTED. A job whose call was cancelled or whose deadline
// passed while it waited is finished without doing the work.
//
// AddView, AddViews and DeleteObject take raw ByteBuffers and parse them
// here, so that a request protobuf refuses to parse (most often a string
// that is not UTF-8, which proto3 rejects) is INVALID_ARGUMENT rather than
// gRPC's generic INTERNAL, and a bad view inside an AddViews stream is
// reported in the summary without aborting the stream.
//
// Writes go to the database first (durable) and then to the ModelSet; one
// write mutex keeps the two in the same order across concurrent writers.
// Ownership: db, models and pool are borrowed and must outlive the service
// (and the grpc::Server it is registered with). Thread-safe.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include <grpcpp/grpcpp.h>

#include "mugshot/core/classifier.h"
#include "mugshot/core/pipeline.h"
#include "mugshot/core/status.h"
#include "mugshot/db/database.h"
#include "mugshot/v1/mugshot.grpc.pb.h"
#include "mugshot/wire/codec.h"
#include "thread_pool.h"

namespace mugshot::server {

class AuthorizerSlot;  // auth.h
class ReplicationHub;  // replication.h

struct ServiceConfig {
  std::string version;
  uint64_t max_message_bytes = 64ull << 20;
  wire::Limits limits;
  PipelineOptions defaults;
  // Bearer-token check at the top of every handler (auth.h); null (no
  // --auth-token-file) lets every caller in. A slot, so that SIGHUP can
  // replace the tokens while calls run.
  std::shared_ptr<AuthorizerSlot> authorizer;
  // Non-empty: a read replica of this writer HOST:PORT (follower.h); every
  // write RPC is refused with FAILED_PRECONDITION.
  std::string replica_of;
};

using ServiceBase = v1::Mugshot::WithRawCallbackMethod_AddView<
    v1::Mugshot::WithRawCallbackMethod_AddViews<
        v1::Mugshot::WithRawCallbackMethod_DeleteObject<
            v1::Mugshot::CallbackService>>>;

class MugshotService final : public ServiceBase {
 public:
  // large_pool (optional, else `pool`) runs the Classify calls whose input
  // IsLargeInput calls large, so that however many of those are sent, they
  // never hold every worker of `pool`, and an ordinary frame is still
  // answered beside them. Both pools are borrowed and must outlive the
  // service.
  MugshotService(db::Database* db, ModelSet* models, ThreadPool* pool,
                 ServiceConfig config, ThreadPool* large_pool = nullptr);

  grpc::ServerUnaryReactor* Classify(grpc::CallbackServerContext* ctx,
                                     const v1::ClassifyRequest* request,
                                     v1::ClassifyResponse* response) override;
  grpc::ServerUnaryReactor* AddView(grpc::CallbackServerContext* ctx,
                                    const grpc::ByteBuffer* request,
                                    grpc::ByteBuffer* response) override;
  // Defined in add_views.cc.
  grpc::ServerReadReactor<grpc::ByteBuffer>* AddViews(
      grpc::CallbackServerContext* ctx, grpc::ByteBuffer* response) override;
  grpc::ServerUnaryReactor* ListObjects(
      grpc::CallbackServerContext* ctx, const v1::ListObjectsRequest* request,
      v1::ListObjectsResponse* response) override;
  grpc::ServerUnaryReactor* DeleteObject(grpc::CallbackServerContext* ctx,
                                         const grpc::ByteBuffer* request,
                                         grpc::ByteBuffer* response) override;
  grpc::ServerUnaryReactor* DeleteView(
      grpc::CallbackServerContext* ctx, const v1::DeleteViewRequest* request,
      v1::DeleteViewResponse* response) override;
  grpc::ServerUnaryReactor* GetInfo(grpc::CallbackServerContext* ctx,
                                    const v1::GetInfoRequest* request,
                                    v1::GetInfoResponse* response) override;
  // Defined in replication.cc.
  grpc::ServerWriteReactor<v1::ViewChange>* WatchViews(
      grpc::CallbackServerContext* ctx,
      const v1::WatchViewsRequest* request) override;

  // Replication wiring (replication.cc), before the server starts: the hub
  // serving WatchViews and told of every committed write (null: WatchViews
  // is UNIMPLEMENTED), and on a replica the source of GetInfo's replica
  // status. Both must outlive the grpc::Server.
  void SetReplication(ReplicationHub* hub,
                      std::function<void(v1::ReplicaStatus*)> replica_status);
  // Held while the database and the ModelSet change together; a replica's
  // follower applies changes under it too.
  std::mutex& write_mutex() { return write_mu_; }

  // The work behind each RPC, on a pool thread. Public for the AddViews
  // reactor.
  // cancelled (optional) is polled between pipeline stages; when it turns
  // true the call stops with kDeadlineExceeded instead of finishing work
  // nobody waits for.
  Status DoClassify(const v1::ClassifyRequest& req, v1::ClassifyResponse* out,
                    std::function<bool()> cancelled = nullptr);
  Status DoAddView(const v1::AddViewRequest& req, v1::AddViewResponse* out,
                   std::function<bool()> cancelled = nullptr);
  // DoAddView in its two halves, for the AddViews reactor's group commit.
  // PrepareView validates the request and computes the view to store (no
  // database access, no lock). CommitViews stores prepared views in one
  // database transaction (db::Database::AddViews) and then indexes the
  // created ones, under the write mutex; one entry per view, in order
  // (a view stored but not indexed is kInternal, as in DoAddView).
  // cancelled (optional) is polled while a scene is segmented.
  Status PrepareView(const v1::AddViewRequest& req, db::StoredView* view,
                     std::function<bool()> cancelled = nullptr);
  StatusOr<std::vector<StatusOr<db::AddResult>>> CommitViews(
      const std::vector<db::StoredView>& views);
  Status DoListObjects(v1::ListObjectsResponse* out);
  Status DoDeleteObject(const v1::DeleteObjectRequest& req,
                        v1::DeleteObjectResponse* out);
  Status DoDeleteView(const v1::DeleteViewRequest& req);
  Status DoGetInfo(v1::GetInfoResponse* out);

  ThreadPool& pool() { return *pool_; }

 private:
  // replication.cc
  Status RefuseWriteOnReplica() const;
  grpc::ServerReadReactor<grpc::ByteBuffer>* RefusedAddViews() const;
  void NotifyReplicas();
  Status FillReplicationInfo(v1::GetInfoResponse* out);

  db::Database* db_;
  ModelSet* models_;
  ThreadPool* pool_;
  ThreadPool* large_pool_;
  const ServiceConfig config_;
  std::mutex write_mu_;
  ReplicationHub* hub_ = nullptr;
  std::function<void(v1::ReplicaStatus*)> replica_status_;
};

}  // namespace mugshot::server
