// MugshotService's unary handlers (check access, dispatch to the pool,
// finish) and the work behind every RPC: classify, prepare and commit
// views, list, delete and describe. AddViews is in add_views.cc,
// WatchViews and the replica rules in replication.cc.
#include "service.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <functional>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "auth.h"
#include "call_util.h"
#include "convert.h"
#include "mugshot/core/descriptors.h"
#include "mugshot/core/segmentation.h"
#include "status_util.h"
#include "text.h"

namespace mugshot::server {
namespace {

using internal::Abandoned;
using internal::Busy;
using internal::CallCancelled;
using internal::Clock;
using internal::LogRequest;
using internal::MsSince;
using internal::ParseRaw;
using internal::SerializeRaw;

// Read once: glibc answers hardware_concurrency() by opening and parsing
// /sys/devices/system/cpu/online, which every Classify would pay for.
std::size_t HardwareThreads() {
  static const std::size_t hw = [] {
    const unsigned n = std::thread::hardware_concurrency();
    return n == 0 ? std::size_t{1} : std::size_t{n};
  }();
  return hw;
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
  if (!pool.TrySubmit(std::move(job), &queued, ctx->deadline())) {
    grpc::Status busy = Busy(queued);
    LogRequest(method, peer, t0, busy);
    reactor->Finish(busy);
  }
  return reactor;
}

v1::Geometry* SetGeometry(const Geometry& g, v1::Geometry* out) {
  ToProto(g, out);
  return out;
}

}  // namespace

MugshotService::MugshotService(db::Database* db, ModelSet* models,
                               ThreadPool* pool, ServiceConfig config,
                               ThreadPool* large_pool)
    : db_(db),
      models_(models),
      pool_(pool),
      large_pool_(large_pool != nullptr ? large_pool : pool),
      config_(std::move(config)) {}

// ------------------------------------------------------------- handlers

grpc::ServerUnaryReactor* MugshotService::Classify(
    grpc::CallbackServerContext* ctx, const v1::ClassifyRequest* request,
    v1::ClassifyResponse* response) {
  if (auto denied = CheckAccess(config_.authorizer.get(), ctx, Access::kRead,
                                "Classify")) {
    return denied;
  }
  ThreadPool& pool =
      IsLargeInput(request->cloud()) ? *large_pool_ : *pool_;
  return Dispatch(pool, ctx, "Classify", [this, ctx, request, response] {
    return DoClassify(*request, response, CallCancelled(ctx));
  });
}

grpc::ServerUnaryReactor* MugshotService::AddView(
    grpc::CallbackServerContext* ctx, const grpc::ByteBuffer* request,
    grpc::ByteBuffer* response) {
  if (auto denied = CheckAccess(config_.authorizer.get(), ctx, Access::kWrite,
                                "AddView")) {
    return denied;
  }
  return Dispatch(*pool_, ctx, "AddView", [this, ctx, request, response] {
    v1::AddViewRequest req;
    MUGSHOT_RETURN_IF_ERROR(ParseRaw(*request, &req));
    v1::AddViewResponse resp;
    MUGSHOT_RETURN_IF_ERROR(DoAddView(req, &resp, CallCancelled(ctx)));
    return SerializeRaw(resp, response);
  });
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
                                  v1::ClassifyResponse* out,
                                  std::function<bool()> cancelled) {
  const auto t0 = Clock::now();
  if (!req.has_cloud()) return InvalidArgumentError("request.cloud is missing");
  MUGSHOT_ASSIGN_OR_RETURN(
      PipelineOptions options,
      ApplyClassifyOptions(req.options(), config_.defaults));
  // This worker plus the pool's idle ones' share of the cores: on an idle
  // server that halves a multi-object frame's latency (the colour image
  // decodes beside the depth, clusters are described in parallel); on a
  // busy one (no idle worker) it is 1 and costs nothing.
  options.threads = static_cast<int>(
      std::min<std::size_t>(1 + pool_->idle(), HardwareThreads()));
  MUGSHOT_ASSIGN_OR_RETURN(
      DecodedCloud in, DecodeCloud(req.cloud(), config_.limits,
                                   static_cast<std::size_t>(options.threads)));
  const double decode_ms = MsSince(t0);
  if (models_->size() == 0) {
    return FailedPreconditionError(
        "no objects in the database: add views first");
  }

  options.cancelled = std::move(cancelled);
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

Status MugshotService::PrepareView(const v1::AddViewRequest& req,
                                   db::StoredView* out_view,
                                   std::function<bool()> cancelled) {
  MUGSHOT_RETURN_IF_ERROR(RefuseWriteOnReplica());
  MUGSHOT_RETURN_IF_ERROR(ValidateObjectName(req.object()));
  MUGSHOT_RETURN_IF_ERROR(ValidateMetadata(req.metadata()));
  if (!req.has_cloud()) return InvalidArgumentError("request.cloud is missing");
  MUGSHOT_ASSIGN_OR_RETURN(DecodedCloud in,
                           DecodeCloud(req.cloud(), config_.limits));

  // The view is the largest object of a scene, or the cluster without the
  // background behind it.
  Cloud::Ptr cluster = in.cloud;
  std::optional<Eigen::Vector4f> plane = in.plane;
  float quantum_m = 0.001f;
  if (req.cloud().has_cluster()) quantum_m = req.cloud().cluster().quantum_m();
  if (in.kind == InputKind::kScene) {
    SegmentationOptions segmentation = config_.defaults.segmentation;
    segmentation.cancelled = cancelled;
    auto seg = SegmentScene(*in.cloud, segmentation);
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
  } else {
    // What RecognizeCluster classifies is what is stored (and reindexed).
    cluster = DropBackground(*in.cloud, config_.defaults.segmentation);
  }

  // The stages below poll no deadline of their own: a call past it stops
  // between them rather than running the rest for nobody.
  const auto stop_if_cancelled = [&cancelled](const char* before) {
    if (cancelled && cancelled()) {
      return Status(StatusCode::kDeadlineExceeded,
                    std::string("AddView stopped before ") + before +
                        ": the call's deadline passed or it was cancelled");
    }
    return OkStatus();
  };
  MUGSHOT_RETURN_IF_ERROR(stop_if_cancelled("encoding the view"));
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
  MUGSHOT_RETURN_IF_ERROR(stop_if_cancelled("its descriptors"));
  DescriptorOptions descriptor_options = config_.defaults.descriptors;
  descriptor_options.cancelled = cancelled;
  MUGSHOT_ASSIGN_OR_RETURN(ViewDescriptor descriptor,
                           ComputeDescriptors(*CloudFromPoints(stored), plane,
                                              descriptor_options));

  db::StoredView& view = *out_view;
  view = db::StoredView();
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
  return OkStatus();
}

Status MugshotService::DoAddView(const v1::AddViewRequest& req,
                                 v1::AddViewResponse* out,
                                 std::function<bool()> cancelled) {
  db::StoredView view;
  MUGSHOT_RETURN_IF_ERROR(PrepareView(req, &view, std::move(cancelled)));
  db::AddResult added;
  {
    std::lock_guard<std::mutex> lock(write_mu_);
    MUGSHOT_ASSIGN_OR_RETURN(added, db_->AddView(view));
    if (added.created) NotifyReplicas();
    if (added.created) {
      Status s = models_->Add({added.view_id, view.object, view.descriptor});
      if (!s.ok()) {
        return InternalError(
            "view " + std::to_string(added.view_id) +
            " is stored but could not be indexed: " + s.ToString());
      }
    }
  }
  out->set_view_id(added.view_id);
  out->set_created(added.created);
  SetGeometry(view.descriptor.geometry, out->mutable_geometry());
  return OkStatus();
}

StatusOr<std::vector<StatusOr<db::AddResult>>> MugshotService::CommitViews(
    const std::vector<db::StoredView>& views) {
  MUGSHOT_RETURN_IF_ERROR(RefuseWriteOnReplica());
  // As in DoAddView: the database first (durable), then the ModelSet, under
  // one lock so concurrent writers reach both in the same order.
  std::lock_guard<std::mutex> lock(write_mu_);
  MUGSHOT_ASSIGN_OR_RETURN(std::vector<StatusOr<db::AddResult>> results,
                           db_->AddViews(views));
  bool any_created = false;
  for (std::size_t i = 0; i < results.size(); ++i) {
    if (!results[i].ok() || !results[i]->created) continue;
    any_created = true;
    const int64_t id = results[i]->view_id;
    Status s = models_->Add({id, views[i].object, views[i].descriptor});
    if (!s.ok()) {
      results[i] =
          InternalError("view " + std::to_string(id) +
                        " is stored but could not be indexed: " + s.ToString());
    }
  }
  if (any_created) NotifyReplicas();
  return results;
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
  MUGSHOT_RETURN_IF_ERROR(ValidateNameLookup(req.name()));
  std::lock_guard<std::mutex> lock(write_mu_);
  StatusOr<int64_t> deleted_or = db_->DeleteObject(req.name());
  if (deleted_or.status().code() == StatusCode::kNotFound) {
    return NotFoundError("object \"" + Printable(req.name()) +
                         "\" does not exist");
  }
  MUGSHOT_ASSIGN_OR_RETURN(int64_t deleted, std::move(deleted_or));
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
