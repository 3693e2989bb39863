// The call helpers of call_util.h.
#include "call_util.h"

#include <spdlog/spdlog.h>

#include <mutex>

#include "text.h"

namespace mugshot::server::internal {
namespace {

// Failure lines LogRequest writes a second at most.
constexpr int kFailureLinesPerSecond = 20;

}  // namespace

double MsSince(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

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

}  // namespace mugshot::server::internal
