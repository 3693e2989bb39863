#include "service.h"

#include <grpcpp/support/proto_buffer_reader.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "auth.h"
#include "convert.h"
#include "mugshot/core/descriptors.h"
#include "mugshot/core/segmentation.h"
#include "status_util.h"

namespace mugshot::server {
namespace {

using Clock = std::chrono::steady_clock;

double MsSince(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

// One info line per request: method, peer, latency, outcome.
void LogRequest(const char* method, const std::string& peer,
                Clock::time_point t0, const grpc::Status& s) {
  const double ms = MsSince(t0);
  const char* code = StatusCodeName(static_cast<StatusCode>(s.error_code()));
  if (s.ok()) {
    spdlog::info("{} peer={} {:.1f} ms -> OK", method, peer, ms);
  } else {
    spdlog::info("{} peer={} {:.1f} ms -> {}: {}", method, peer, ms, code,
                 s.error_message());
  }
}

// Status for a call that is no longer worth answering, if any.
std::optional<grpc::Status> Abandoned(grpc::CallbackServerContext* ctx) {
  const bool expired = ctx->deadline() <= std::chrono::system_clock::now();
  if (expired) {
    return grpc::Status(grpc::StatusCode::DEADLINE_EXCEEDED,
                        "deadline expired while the request was queued");
  }
  if (ctx->IsCancelled()) {
    return grpc::Status(grpc::StatusCode::CANCELLED,
                        "call cancelled while the request was queued");
  }
  return std::nullopt;
}

grpc::Status Busy(std::size_t queued) {
  return grpc::Status(
      grpc::StatusCode::RESOURCE_EXHAUSTED,
      "server busy: " + std::to_string(queued) + " requests queued");
}

template <typename T>
Status ParseRaw(const grpc::ByteBuffer& raw, T* msg) {
  grpc::ByteBuffer copy(raw);  // shares the slices; the reader consumes it
  grpc::ProtoBufferReader reader(&copy);
  if (!msg->ParseFromZeroCopyStream(&reader)) {
    return InvalidArgumentError(
        "request is not a valid " + T::descriptor()->full_name() +
        ": malformed protobuf, or a string field that is not valid UTF-8");
  }
  return OkStatus();
}

template <typename T>
Status SerializeRaw(const T& msg, grpc::ByteBuffer* out) {
  bool own = false;
  grpc::Status s = grpc::SerializationTraits<T>::Serialize(msg, out, &own);
  if (!s.ok()) return InternalError("cannot serialize the response");
  return OkStatus();
}

// Runs work on the pool and finishes the unary call with its status.
grpc::ServerUnaryReactor* Dispatch(ThreadPool& pool,
                                   grpc::CallbackServerContext* ctx,
                                   const char* method,
                                   std::function<Status()> work) {
  grpc::ServerUnaryReactor* reactor = ctx->DefaultReactor();
  const auto t0 = Clock::now();
  std::string peer = ctx->peer();
  auto job = [ctx, reactor, method, peer, t0, work = std::move(work)] {
    grpc::Status status;
    if (auto gone = Abandoned(ctx)) {
      status = *gone;
    } else {
      Status s;
      try {
        s = work();
      } catch (const std::exception& e) {
        s = InternalError(std::string("unexpected exception: ") + e.what());
      }
      status = ToGrpcStatus(s);
    }
    LogRequest(method, peer, t0, status);
    reactor->Finish(status);
  };
  std::size_t queued = 0;
  if (!pool.TrySubmit(std::move(job), &queued)) {
    grpc::Status busy = Busy(queued);
    LogRequest(method, peer, t0, busy);
    reactor->Finish(busy);
  }
  return reactor;
}

// Client-streaming AddViews: each view is parsed and stored on the pool,
// one at a time, and the next read starts only when it is done, so a stream
// never holds more than one view in memory or more than one pool slot.
class AddViewsReactor final : public grpc::ServerReadReactor<grpc::ByteBuffer> {
 public:
  AddViewsReactor(MugshotService* service, grpc::CallbackServerContext* ctx,
                  grpc::ByteBuffer* response)
      : service_(service),
        ctx_(ctx),
        response_(response),
        peer_(ctx->peer()),
        t0_(Clock::now()) {
    StartRead(&buffer_);
  }

  void OnReadDone(bool ok) override {
    if (!ok) {  // end of stream, or the call was cancelled
      if (ctx_->IsCancelled()) {
        Complete(grpc::Status(grpc::StatusCode::CANCELLED, "call cancelled"));
        return;
      }
      Status serialized;
      {
        std::lock_guard<std::mutex> lock(mu_);
        serialized = SerializeRaw(summary_, response_);
      }
      Complete(ToGrpcStatus(serialized));
      return;
    }
    grpc::ByteBuffer message;
    {
      // Reads and the Process jobs are strictly sequential (each Process
      // starts the next read), but that order passes through gRPC's own
      // threads, which TSan cannot see in Debian's uninstrumented libgrpc.
      // The lock makes the hand-over explicit; it is never contended.
      std::lock_guard<std::mutex> lock(mu_);
      message = buffer_;
      buffer_.Clear();
    }
    std::size_t queued = 0;
    if (!service_->pool().TrySubmit([this, message] { Process(message); },
                                    &queued)) {
      grpc::Status busy = Busy(queued);
      uint32_t received = 0;
      {
        std::lock_guard<std::mutex> lock(mu_);
        received = summary_.received();
      }
      Complete(grpc::Status(busy.error_code(), busy.error_message() +
                                                   " (after " +
                                                   std::to_string(received) +
                                                   " views of the stream)"));
    }
  }

  void OnDone() override { delete this; }

 private:
  void Process(const grpc::ByteBuffer& message) {
    if (auto gone = Abandoned(ctx_)) {
      Complete(*gone);
      return;
    }
    uint32_t index = 0;
    {
      std::lock_guard<std::mutex> lock(mu_);
      index = summary_.received();
      summary_.set_received(index + 1);
    }
    v1::AddViewRequest req;
    v1::AddViewResponse resp;
    Status s = ParseRaw(message, &req);
    if (s.ok()) {
      try {
        s = service_->DoAddView(req, &resp);
      } catch (const std::exception& e) {
        s = InternalError(std::string("unexpected exception: ") + e.what());
      }
    }
    {
      std::lock_guard<std::mutex> lock(mu_);
      Record(index, s, resp);
    }
    StartRead(&buffer_);  // outside the lock: a reaction may run inline
  }

  // Requires mu_.
  void Record(uint32_t index, const Status& s,
              const v1::AddViewResponse& resp) {
    if (s.ok()) {
      summary_.add_view_ids(resp.view_id());
      if (resp.created()) {
        summary_.set_created(summary_.created() + 1);
      } else {
        summary_.set_duplicates(summary_.duplicates() + 1);
      }
    } else {
      summary_.add_view_ids(0);
      summary_.set_failed(summary_.failed() + 1);
      summary_.add_errors("view " + std::to_string(index) + ": " +
                          s.ToString());
    }
  }

  void Complete(const grpc::Status& status) {
    {
      std::lock_guard<std::mutex> lock(mu_);
      spdlog::info("AddViews received={} created={} duplicates={} failed={}",
                   summary_.received(), summary_.created(),
                   summary_.duplicates(), summary_.failed());
    }
    LogRequest("AddViews", peer_, t0_, status);
    Finish(status);
  }

  MugshotService* service_;
  grpc::CallbackServerContext* ctx_;
  grpc::ByteBuffer* response_;
  const std::string peer_;
  const Clock::time_point t0_;
  std::mutex mu_;
  grpc::ByteBuffer buffer_;       // guarded by mu_ outside gRPC's read
  v1::AddViewsResponse summary_;  // guarded by mu_
};

v1::Geometry* SetGeometry(const Geometry& g, v1::Geometry* out) {
  ToProto(g, out);
  return out;
}

}  // namespace

MugshotService::MugshotService(db::Database* db, ModelSet* models,
                               ThreadPool* pool, ServiceConfig config)
    : db_(db), models_(models), pool_(pool), config_(std::move(config)) {}

// ------------------------------------------------------------- handlers

grpc::ServerUnaryReactor* MugshotService::Classify(
    grpc::CallbackServerContext* ctx, const v1::ClassifyRequest* request,
    v1::ClassifyResponse* response) {
  if (auto denied = CheckAccess(config_.authorizer.get(), ctx, Access::kRead,
                                "Classify")) {
    return denied;
  }
  return Dispatch(*pool_, ctx, "Classify", [this, request, response] {
    return DoClassify(*request, response);
  });
}

grpc::ServerUnaryReactor* MugshotService::AddView(
    grpc::CallbackServerContext* ctx, const grpc::ByteBuffer* request,
    grpc::ByteBuffer* response) {
  if (auto denied = CheckAccess(config_.authorizer.get(), ctx, Access::kWrite,
                                "AddView")) {
    return denied;
  }
  return Dispatch(*pool_, ctx, "AddView", [this, request, response] {
    v1::AddViewRequest req;
    MUGSHOT_RETURN_IF_ERROR(ParseRaw(*request, &req));
    v1::AddViewResponse resp;
    MUGSHOT_RETURN_IF_ERROR(DoAddView(req, &resp));
    return SerializeRaw(resp, response);
  });
}

grpc::ServerReadReactor<grpc::ByteBuffer>* MugshotService::AddViews(
    grpc::CallbackServerContext* ctx, grpc::ByteBuffer* response) {
  if (auto denied = CheckAccess(config_.authorizer.get(), ctx, Access::kWrite,
                                "AddViews")) {
    return denied;
  }
  if (!config_.replica_of.empty()) return RefusedAddViews();
  return new AddViewsReactor(this, ctx, response);
}

grpc::ServerUnaryReactor* MugshotService::ListObjects(
    grpc::CallbackServerContext* ctx, const v1::ListObjectsRequest* /*req*/,
    v1::ListObjectsResponse* response) {
  if (auto denied = CheckAccess(config_.authorizer.get(), ctx, Access::kRead,
                                "ListObjects")) {
    return denied;
  }
  return Dispatch(*pool_, ctx, "ListObjects",
                  [this, response] { return DoListObjects(response); });
}

grpc::ServerUnaryReactor* MugshotService::DeleteObject(
    grpc::CallbackServerContext* ctx, const grpc::ByteBuffer* request,
    grpc::ByteBuffer* response) {
  if (auto denied = CheckAccess(config_.authorizer.get(), ctx, Access::kWrite,
                                "DeleteObject")) {
    return denied;
  }
  return Dispatch(*pool_, ctx, "DeleteObject", [this, request, response] {
    v1::DeleteObjectRequest req;
    MUGSHOT_RETURN_IF_ERROR(ParseRaw(*request, &req));
    v1::DeleteObjectResponse resp;
    MUGSHOT_RETURN_IF_ERROR(DoDeleteObject(req, &resp));
    return SerializeRaw(resp, response);
  });
}

grpc::ServerUnaryReactor* MugshotService::DeleteView(
    grpc::CallbackServerContext* ctx, const v1::DeleteViewRequest* request,
    v1::DeleteViewResponse* /*response*/) {
  if (auto denied = CheckAccess(config_.authorizer.get(), ctx, Access::kWrite,
                                "DeleteView")) {
    return denied;
  }
  return Dispatch(*pool_, ctx, "DeleteView",
                  [this, request] { return DoDeleteView(*request); });
}

grpc::ServerUnaryReactor* MugshotService::GetInfo(
    grpc::CallbackServerContext* ctx, const v1::GetInfoRequest* /*req*/,
    v1::GetInfoResponse* response) {
  if (auto denied = CheckAccess(config_.authorizer.get(), ctx, Access::kRead,
                                "GetInfo")) {
    return denied;
  }
  return Dispatch(*pool_, ctx, "GetInfo",
                  [this, response] { return DoGetInfo(response); });
}

// ------------------------------------------------------------------ work

Status MugshotService::DoClassify(const v1::ClassifyRequest& req,
                                  v1::ClassifyResponse* out) {
  const auto t0 = Clock::now();
  if (!req.has_cloud()) return InvalidArgumentError("request.cloud is missing");
  MUGSHOT_ASSIGN_OR_RETURN(
      PipelineOptions options,
      ApplyClassifyOptions(req.options(), config_.defaults));
  MUGSHOT_ASSIGN_OR_RETURN(DecodedCloud in,
                           DecodeCloud(req.cloud(), config_.limits));
  const double decode_ms = MsSince(t0);
  if (models_->size() == 0) {
    return FailedPreconditionError(
        "no objects in the database: add views first");
  }

  SceneResult result;
  if (in.kind == InputKind::kScene) {
    auto r = RecognizeScene(*in.cloud, *models_, options);
    if (r.ok()) {
      result = std::move(r).value();
    } else if (r.status().code() == StatusCode::kNotFound) {
      // No supporting plane: nothing stands on one, so no objects.
      spdlog::debug("Classify: {}", r.status().ToString());
    } else {
      return r.status();
    }
  } else {
    MUGSHOT_ASSIGN_OR_RETURN(
        result, RecognizeCluster(*in.cloud, in.plane, *models_, options));
  }
  ToProto(result, req.options().include_indices(), out);
  if (!result.plane.has_value() && in.plane.has_value()) {
    for (int i = 0; i < 4; ++i) out->add_plane((*in.plane)[i]);
  }
  out->mutable_timings()->set_decode_ms(decode_ms);
  out->mutable_timings()->set_total_ms(MsSince(t0));
  return OkStatus();
}

Status MugshotService::DoAddView(const v1::AddViewRequest& req,
                                 v1::AddViewResponse* out) {
  MUGSHOT_RETURN_IF_ERROR(RefuseWriteOnReplica());
  MUGSHOT_RETURN_IF_ERROR(ValidateObjectName(req.object()));
  MUGSHOT_RETURN_IF_ERROR(ValidateMetadata(req.metadata()));
  if (!req.has_cloud()) return InvalidArgumentError("request.cloud is missing");
  MUGSHOT_ASSIGN_OR_RETURN(DecodedCloud in,
                           DecodeCloud(req.cloud(), config_.limits));

  // The view is the largest object of a scene, or the cluster as given.
  Cloud::Ptr cluster = in.cloud;
  std::optional<Eigen::Vector4f> plane = in.plane;
  float quantum_m = 0.001f;
  if (req.cloud().has_cluster()) quantum_m = req.cloud().cluster().quantum_m();
  if (in.kind == InputKind::kScene) {
    auto seg = SegmentScene(*in.cloud, config_.defaults.segmentation);
    if (!seg.ok()) {
      if (seg.status().code() == StatusCode::kNotFound) {
        return InvalidArgumentError("scene: " + seg.status().message());
      }
      return seg.status();
    }
    if (seg->objects.empty()) {
      return InvalidArgumentError(
          "scene holds no object above its supporting plane");
    }
    cluster = seg->objects.front().cloud;
    plane = seg->plane.coefficients;
  }

  // Descriptors are computed from the canonical stored blob, not from the
  // request's floats, so that --reindex reproduces them exactly.
  wire::Points points = PointsFromCloud(*cluster);
  if (points.size() < static_cast<std::size_t>(kMinClusterPoints)) {
    return InvalidArgumentError("view has " + std::to_string(points.size()) +
                                " finite points; at least " +
                                std::to_string(kMinClusterPoints) +
                                " are needed");
  }
  MUGSHOT_ASSIGN_OR_RETURN(std::string blob,
                           wire::EncodeCluster(points, quantum_m));
  const auto count = static_cast<uint32_t>(points.size());
  MUGSHOT_ASSIGN_OR_RETURN(
      wire::Points stored,
      wire::DecodeCluster(blob, count, quantum_m, config_.limits));
  MUGSHOT_ASSIGN_OR_RETURN(ViewDescriptor descriptor,
                           ComputeDescriptors(*CloudFromPoints(stored), plane,
                                              config_.defaults.descriptors));

  db::StoredView view;
  view.object = req.object();
  view.descriptor = descriptor;
  view.cluster_points = count;
  view.cluster_quantum_m = quantum_m;
  if (plane.has_value())
    view.plane = {(*plane)[0], (*plane)[1], (*plane)[2], (*plane)[3]};
  std::string keyed = req.object();
  keyed.push_back('\0');
  keyed += blob;
  view.content_hash = wire::ContentHash(keyed);
  view.cluster_blob = std::move(blob);
  for (const auto& [k, v] : req.metadata()) view.metadata[k] = v;

  db::AddResult added;
  {
    std::lock_guard<std::mutex> lock(write_mu_);
    MUGSHOT_ASSIGN_OR_RETURN(added, db_->AddView(view));
    if (added.created) NotifyReplicas();
    if (added.created) {
      Status s = models_->Add({added.view_id, req.object(), descriptor});
      if (!s.ok()) {
        return InternalError(
            "view " + std::to_string(added.view_id) +
            " is stored but could not be indexed: " + s.ToString());
      }
    }
  }
  out->set_view_id(added.view_id);
  out->set_created(added.created);
  SetGeometry(descriptor.geometry, out->mutable_geometry());
  return OkStatus();
}

Status MugshotService::DoListObjects(v1::ListObjectsResponse* out) {
  MUGSHOT_ASSIGN_OR_RETURN(std::vector<db::ObjectSummary> objects,
                           db_->ListObjects());
  std::sort(objects.begin(), objects.end(),
            [](const auto& a, const auto& b) { return a.name < b.name; });
  for (const db::ObjectSummary& o : objects) {
    v1::ObjectInfo* info = out->add_objects();
    info->set_name(o.name);
    info->set_view_count(static_cast<uint32_t>(o.view_count));
    SetGeometry(o.mean, info->mutable_mean_geometry());
    SetGeometry(o.min, info->mutable_min_geometry());
    SetGeometry(o.max, info->mutable_max_geometry());
    info->mutable_created()->set_seconds(o.created_unix_ms / 1000);
    info->mutable_created()->set_nanos(
        static_cast<int32_t>((o.created_unix_ms % 1000) * 1000000));
  }
  return OkStatus();
}

Status MugshotService::DoDeleteObject(const v1::DeleteObjectRequest& req,
                                      v1::DeleteObjectResponse* out) {
  MUGSHOT_RETURN_IF_ERROR(RefuseWriteOnReplica());
  if (req.name().empty()) return InvalidArgumentError("name is empty");
  std::lock_guard<std::mutex> lock(write_mu_);
  MUGSHOT_ASSIGN_OR_RETURN(int64_t deleted, db_->DeleteObject(req.name()));
  if (deleted == 0) {
    return NotFoundError("object '" + req.name() + "' does not exist");
  }
  NotifyReplicas();
  models_->RemoveObject(req.name());
  out->set_views_deleted(static_cast<uint32_t>(deleted));
  return OkStatus();
}

Status MugshotService::DoDeleteView(const v1::DeleteViewRequest& req) {
  MUGSHOT_RETURN_IF_ERROR(RefuseWriteOnReplica());
  if (req.view_id() <= 0) {
    return InvalidArgumentError("view_id must be > 0 (got " +
                                std::to_string(req.view_id()) + ")");
  }
  std::lock_guard<std::mutex> lock(write_mu_);
  Status s = db_->DeleteView(req.view_id());
  if (s.code() == StatusCode::kNotFound) {
    return NotFoundError("view " + std::to_string(req.view_id()) +
                         " does not exist");
  }
  MUGSHOT_RETURN_IF_ERROR(s);
  NotifyReplicas();
  // The view may be absent from the set only if indexing it failed earlier.
  (void)models_->RemoveView(req.view_id());
  return OkStatus();
}

Status MugshotService::DoGetInfo(v1::GetInfoResponse* out) {
  out->set_version(config_.version);
  out->set_descriptor_settings(config_.defaults.descriptors.Fingerprint());
  for (Metric m : kAllMetrics) out->add_metrics(std::string(MetricName(m)));
  for (Stages s :
       {Stages::kVfh, Stages::kVfhGeometry, Stages::kVfhGeometryColor}) {
    out->add_stages(StagesName(s));
  }
  MUGSHOT_ASSIGN_OR_RETURN(int64_t objects, db_->ObjectCount());
  MUGSHOT_ASSIGN_OR_RETURN(int64_t views, db_->ViewCount());
  out->set_object_count(static_cast<uint32_t>(objects));
  out->set_view_count(static_cast<uint64_t>(views));
  out->set_database_bytes(
      static_cast<uint64_t>(std::max<int64_t>(0, db_->SizeBytes())));
  out->set_database_path(db_->path());
  out->set_max_message_bytes(config_.max_message_bytes);
  MUGSHOT_RETURN_IF_ERROR(FillReplicationInfo(out));
  return OkStatus();
}

}  // namespace mugshot::server
