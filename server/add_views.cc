// The client-streaming AddViews RPC: its handler and the reactor that
// prepares, group-commits and acknowledges the stream's views.
#include <grpcpp/alarm.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "auth.h"
#include "call_util.h"
#include "service.h"
#include "status_util.h"

namespace mugshot::server {
namespace {

using internal::Abandoned;
using internal::Busy;
using internal::CallCancelled;
using internal::Clock;
using internal::LogRequest;
using internal::ParseRaw;
using internal::SerializeRaw;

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

}  // namespace

grpc::ServerReadReactor<grpc::ByteBuffer>* MugshotService::AddViews(
    grpc::CallbackServerContext* ctx, grpc::ByteBuffer* response) {
  if (auto denied = CheckAccess(config_.authorizer.get(), ctx, Access::kWrite,
                                "AddViews")) {
    return denied;
  }
  if (!config_.replica_of.empty()) return RefusedAddViews();
  return new AddViewsReactor(this, ctx, response);
}

}  // namespace mugshot::server
