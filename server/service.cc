#include "service.h"

#include <grpcpp/alarm.h>
#include <grpcpp/support/proto_buffer_reader.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "auth.h"
#include "convert.h"
#include "mugshot/core/descriptors.h"
#include "mugshot/core/segmentation.h"
#include "status_util.h"
#include "text.h"

namespace mugshot::server {
namespace {

// Read once: glibc answers hardware_concurrency() by opening and parsing
// /sys/devices/system/cpu/online, which showed in the 8-client profile.
std::size_t HardwareThreads() {
  static const std::size_t hw = [] {
    const unsigned n = std::thread::hardware_concurrency();
    return n == 0 ? std::size_t{1} : std::size_t{n};
  }();
  return hw;
}

using Clock = std::chrono::steady_clock;

double MsSince(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

// One info line per request: method, peer, latency, outcome. Failures are
// written at most kFailureLinesPerSecond a second; the rest are counted into
// the next line written, so a flood of bad requests cannot fill the disk.
// Thread-safe.
constexpr int kFailureLinesPerSecond = 20;
void LogRequest(const char* method, const std::string& peer,
                Clock::time_point t0, const grpc::Status& s) {
  const double ms = MsSince(t0);
  if (s.ok()) {
    spdlog::info("{} peer={} {:.1f} ms -> OK", method, Printable(peer), ms);
    return;
  }
  static std::mutex mu;
  static Clock::time_point window_start;
  static int written = 0;
  static long suppressed = 0;
  long dropped = 0;
  {
    std::lock_guard<std::mutex> lock(mu);
    const auto now = Clock::now();
    if (now - window_start >= std::chrono::seconds(1)) {
      window_start = now;
      written = 0;
    }
    if (written == kFailureLinesPerSecond) {
      ++suppressed;
      return;
    }
    ++written;
    dropped = suppressed;
    suppressed = 0;
  }
  const char* code = StatusCodeName(static_cast<StatusCode>(s.error_code()));
  const std::string more =
      dropped > 0
          ? fmt::format(" ({} more failed requests not logged)", dropped)
          : std::string();
  spdlog::info("{} peer={} {:.1f} ms -> {}: {}{}", method, Printable(peer), ms,
               code, Printable(s.error_message(), 512), more);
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

// "The call's deadline has passed or the client went away": what the work
// behind an RPC polls so as not to finish for nobody. Thread-safe.
std::function<bool()> CallCancelled(grpc::CallbackServerContext* ctx) {
  const auto deadline = ctx->deadline();
  return [ctx, deadline] {
    return std::chrono::system_clock::now() >= deadline || ctx->IsCancelled();
  };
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
  if (!pool.TrySubmit(std::move(job), &queued, ctx->deadline())) {
    grpc::Status busy = Busy(queued);
    LogRequest(method, peer, t0, busy);
    reactor->Finish(busy);
  }
  return reactor;
}

// Client-streaming AddViews with group commit.
//
// Each view is parsed and prepared (segmentation, descriptors:
// MugshotService::PrepareView) on the pool, one at a time in stream order,
// and buffered. A commit stores buffered views in ONE database transaction,
// i.e. one fsync (MugshotService::CommitViews), and only after it succeeds
// adds them to the ModelSet. A batch is committed when it holds kMaxBatch
// views, when its first view has waited kMaxBatchDelay (checked when a view
// arrives, when a commit ends, and by an alarm for a stream that pauses),
// and at the end of the stream. The summary is sent only after the last
// commit, and a view counts as acknowledged only through the summary, so a
// crash at any point loses nothing that was acknowledged.
//
// Pipelining and bounds: commits run one at a time in stream order (so ids
// grow with the position in the stream), each as a pool job that mostly
// waits for fsync; meanwhile reading and preparing go on into the next
// batch. When that one is full too, the next read waits for the commit. A
// stream thus holds at most two batches plus one message, and at most two
// pool slots (one prepare, one commit).
//
// An aborted stream (cancelled, deadline passed, pool full) finishes with
// that error once a running commit is done, and drops the views it had
// buffered but not committed (none of them was acknowledged).
//
// Lifetime: OnDone is not the end: each pool job and the pending alarm hold
// a reference (holds_), and whoever drops the last one deletes the reactor.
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
    Hold();
    if (!ok) {  // end of stream, or the call was cancelled
      {
        std::lock_guard<std::mutex> lock(mu_);
        ended_ = true;
        if (ctx_->IsCancelled() && !abort_) {
          abort_ = grpc::Status(grpc::StatusCode::CANCELLED, "call cancelled");
        }
      }
      Drive();
      Release();
      return;
    }
    grpc::ByteBuffer message;
    {
      // Reads and the Process jobs are strictly sequential (each Process
      // starts the next read, or hands that to the running commit), but
      // that order passes through gRPC's own threads, which TSan cannot see
      // in Debian's uninstrumented libgrpc. The lock makes the hand-over
      // explicit; it is never contended.
      std::lock_guard<std::mutex> lock(mu_);
      message = buffer_;
      buffer_.Clear();
      ++holds_;  // the Process job's
    }
    std::size_t queued = 0;
    if (!service_->pool().TrySubmit(
            [this, message] {
              Process(message);
              Release();
            },
            &queued, ctx_->deadline())) {
      grpc::Status busy = Busy(queued);
      {
        std::lock_guard<std::mutex> lock(mu_);
        --holds_;  // the job never ran
        ended_ = true;
        if (!abort_) {
          abort_ = grpc::Status(busy.error_code(),
                                busy.error_message() + " (after " +
                                    std::to_string(summary_.received()) +
                                    " views of the stream)");
        }
      }
      Drive();
    }
    Release();
  }

  void OnDone() override {
    bool last = false;
    {
      std::lock_guard<std::mutex> lock(mu_);
      done_ = true;
      last = holds_ == 0;
    }
    if (last) delete this;
  }

 private:
  // A batch commits at this size or age, whichever comes first. 64 views of
  // ~4k points are ~4 MB of blobs; 25 ms bounds how long a prepared view
  // waits before Classify and the replicas can see it.
  static constexpr std::size_t kMaxBatch = 64;
  static constexpr std::chrono::milliseconds kMaxBatchDelay{25};

  struct Prepared {
    uint32_t index = 0;  // position in the stream
    db::StoredView view;
  };
  struct AlarmSlot {
    grpc::Alarm alarm;
    bool set = false;    // Set() has returned
    bool fired = false;  // its callback has run
  };

  void Hold() {
    std::lock_guard<std::mutex> lock(mu_);
    ++holds_;
  }
  // Must be the caller's last use of this.
  void Release() {
    bool last = false;
    {
      std::lock_guard<std::mutex> lock(mu_);
      last = --holds_ == 0 && done_;
    }
    if (last) delete this;
  }

  void Process(const grpc::ByteBuffer& message) {
    if (auto gone = Abandoned(ctx_)) {
      {
        std::lock_guard<std::mutex> lock(mu_);
        ended_ = true;
        if (!abort_) abort_ = *gone;
      }
      Drive();
      return;
    }
    uint32_t index = 0;
    {
      std::lock_guard<std::mutex> lock(mu_);
      index = summary_.received();
      summary_.set_received(index + 1);
      summary_.add_view_ids(0);  // set by the view's commit
    }
    v1::AddViewRequest req;
    db::StoredView view;
    Status s = ParseRaw(message, &req);
    if (s.ok()) {
      try {
        s = service_->PrepareView(req, &view, CallCancelled(ctx_));
      } catch (const std::exception& e) {
        s = InternalError(std::string("unexpected exception: ") + e.what());
      }
    }
    bool read_next = true;
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (s.ok()) {
        if (filling_.empty()) filling_since_ = Clock::now();
        filling_.push_back({index, std::move(view)});
      } else {
        RecordFailure(index, s);
      }
      if (committing_ && filling_.size() >= kMaxBatch) {
        read_parked_ = true;  // the running commit starts the next read
        read_next = false;
      }
    }
    Drive();
    if (read_next) StartRead(&buffer_);
  }

  // Runs on the pool (or inline when the pool is full). Commits `batch`,
  // then any batch that became due meanwhile, in order.
  void Commit(std::vector<Prepared> batch) {
    while (!batch.empty()) {
      std::vector<db::StoredView> views;
      views.reserve(batch.size());
      for (Prepared& p : batch) views.push_back(std::move(p.view));
      StatusOr<std::vector<StatusOr<db::AddResult>>> results =
          InternalError("not committed");
      try {
        results = service_->CommitViews(views);
      } catch (const std::exception& e) {
        results =
            InternalError(std::string("unexpected exception: ") + e.what());
      }
      bool read_next = false;
      {
        std::lock_guard<std::mutex> lock(mu_);
        for (std::size_t i = 0; i < batch.size(); ++i) {
          if (!results.ok()) {
            RecordFailure(batch[i].index, results.status());
          } else if (!(*results)[i].ok()) {
            RecordFailure(batch[i].index, (*results)[i].status());
          } else {
            RecordStored(batch[i].index, *(*results)[i]);
          }
        }
        read_next = std::exchange(read_parked_, false);
        batch = TakeDueBatch();
        committing_ = !batch.empty();
      }
      if (read_next) StartRead(&buffer_);
    }
    Drive();
  }

  // Moves the stream on after any event: starts a due commit, arms the
  // alarm for a batch that is not due yet, or finishes the call. Call
  // without mu_, holding a reference.
  void Drive() {
    std::vector<Prepared> batch;
    AlarmSlot* arm = nullptr;
    Clock::time_point deadline;
    std::optional<grpc::Status> finish;
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (finished_) return;
      if (!committing_) {
        batch = TakeDueBatch();
        committing_ = !batch.empty();
        if (!committing_ && !filling_.empty() && !alarm_pending_) {
          // Slots whose Set() returned and whose callback ran are done with.
          alarms_.erase(
              std::remove_if(alarms_.begin(), alarms_.end(),
                             [](const auto& a) { return a->set && a->fired; }),
              alarms_.end());
          alarms_.push_back(std::make_unique<AlarmSlot>());
          arm = alarms_.back().get();
          alarm_pending_ = true;
          ++holds_;  // the alarm callback's
          deadline = filling_since_ + kMaxBatchDelay;
        }
      }
      if (ended_ && !committing_ && filling_.empty()) {
        finished_ = true;
        finish = FinalStatus();
      }
    }
    if (arm != nullptr) {
      const auto when = std::chrono::system_clock::now() +
                        std::chrono::duration_cast<std::chrono::microseconds>(
                            deadline - Clock::now());
      arm->alarm.Set(when, [this, arm](bool /*expired*/) {
        {
          std::lock_guard<std::mutex> lock(mu_);
          arm->fired = true;
          alarm_pending_ = false;
        }
        Drive();
        Release();
      });
      std::lock_guard<std::mutex> lock(mu_);
      arm->set = true;
    }
    if (!batch.empty()) StartCommit(std::move(batch));
    if (finish) Complete(*finish);
  }

  void StartCommit(std::vector<Prepared> batch) {
    Hold();  // the Commit job's
    // std::function needs a copyable job.
    auto shared = std::make_shared<std::vector<Prepared>>(std::move(batch));
    if (service_->pool().TrySubmit([this, shared] {
          Commit(std::move(*shared));
          Release();
        })) {
      return;
    }
    // The pool is full: commit on this thread rather than drop views that
    // were already prepared.
    Commit(std::move(*shared));
    Release();
  }

  // Requires mu_. The buffered views if they are due for a commit (an
  // aborted stream drops them instead).
  std::vector<Prepared> TakeDueBatch() {
    std::vector<Prepared> out;
    if (abort_) filling_.clear();
    const bool due =
        !filling_.empty() && (ended_ || filling_.size() >= kMaxBatch ||
                              Clock::now() - filling_since_ >= kMaxBatchDelay);
    if (due) out.swap(filling_);
    return out;
  }

  // Requires mu_.
  void RecordFailure(uint32_t index, const Status& s) {
    summary_.set_failed(summary_.failed() + 1);
    errors_.emplace_back(index,
                         "view " + std::to_string(index) + ": " + s.ToString());
  }
  // Requires mu_.
  void RecordStored(uint32_t index, const db::AddResult& added) {
    summary_.set_view_ids(static_cast<int>(index), added.view_id);
    if (added.created) {
      summary_.set_created(summary_.created() + 1);
    } else {
      summary_.set_duplicates(summary_.duplicates() + 1);
    }
  }

  // Requires mu_. The call's outcome; the summary goes into response_.
  grpc::Status FinalStatus() {
    if (abort_) return *abort_;
    // Failures found while preparing are recorded before those of commits
    // that were still running; report them in stream order.
    std::stable_sort(
        errors_.begin(), errors_.end(),
        [](const auto& a, const auto& b) { return a.first < b.first; });
    for (auto& [index, message] : errors_) summary_.add_errors(message);
    return ToGrpcStatus(SerializeRaw(summary_, response_));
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
  // All below guarded by mu_ (buffer_ outside gRPC's read).
  grpc::ByteBuffer buffer_;
  v1::AddViewsResponse summary_;  // view_ids: 0 until the view is stored
  std::vector<std::pair<uint32_t, std::string>> errors_;  // index, message
  std::vector<Prepared> filling_;  // prepared, waiting for a commit
  Clock::time_point filling_since_;
  bool committing_ = false;   // a Commit job owns a batch
  bool read_parked_ = false;  // the next read waits for that commit
  bool ended_ = false;        // no more reads: end of stream, or abort_
  std::optional<grpc::Status> abort_;  // finish with this, not the summary
  bool alarm_pending_ = false;
  std::vector<std::unique_ptr<AlarmSlot>> alarms_;
  bool finished_ = false;  // Finish() called (or about to be)
  int holds_ = 0;
  bool done_ = false;  // OnDone has run
};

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
    segmentation.cancelled = std::move(cancelled);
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
