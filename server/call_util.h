// What the service's handlers share about a call on the callback API: the
// per-request log line, whether a queued call is still worth answering,
// the pool's refusal, and the parsing and serializing of the raw
// ByteBuffer requests and responses (service.cc, add_views.cc).
#pragma once

#include <grpcpp/grpcpp.h>
#include <grpcpp/support/proto_buffer_reader.h>

#include <chrono>
#include <cstddef>
#include <functional>
#include <optional>
#include <string>

#include "mugshot/core/status.h"

namespace mugshot::server::internal {

using Clock = std::chrono::steady_clock;

// Milliseconds from t0 to now.
double MsSince(Clock::time_point t0);

// One info line per request: method, peer, latency, outcome. Failures are
// written at most kFailureLinesPerSecond a second; the rest are counted into
// the next line written, so a flood of bad requests cannot fill the disk.
// Thread-safe.
void LogRequest(const char* method, const std::string& peer,
                Clock::time_point t0, const grpc::Status& s);

// Status for a call that is no longer worth answering, if any.
std::optional<grpc::Status> Abandoned(grpc::CallbackServerContext* ctx);

// "The call's deadline has passed or the client went away": what the work
// behind an RPC polls so as not to finish for nobody. Thread-safe.
std::function<bool()> CallCancelled(grpc::CallbackServerContext* ctx);

// RESOURCE_EXHAUSTED for a call the pool refused with `queued` waiting.
grpc::Status Busy(std::size_t queued);

// A raw request as T; kInvalidArgument when it does not parse.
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

// msg into a raw response; kInternal when it cannot be serialized.
template <typename T>
Status SerializeRaw(const T& msg, grpc::ByteBuffer* out) {
  bool own = false;
  grpc::Status s = grpc::SerializationTraits<T>::Serialize(msg, out, &own);
  if (!s.ok()) return InternalError("cannot serialize the response");
  return OkStatus();
}

}  // namespace mugshot::server::internal
