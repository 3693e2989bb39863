// The only place where mugshot::Status becomes grpc::Status.
#pragma once

#include <grpcpp/support/status.h>

#include "mugshot/core/status.h"

namespace mugshot::server {

// One-to-one: both enums use the canonical code numbers (status.h).
inline grpc::Status ToGrpcStatus(const Status& s) {
  static_assert(static_cast<int>(StatusCode::kResourceExhausted) ==
                grpc::StatusCode::RESOURCE_EXHAUSTED);
  static_assert(static_cast<int>(StatusCode::kUnauthenticated) ==
                grpc::StatusCode::UNAUTHENTICATED);
  if (s.ok()) return grpc::Status::OK;
  return grpc::Status(static_cast<grpc::StatusCode>(s.code()), s.message());
}

}  // namespace mugshot::server
