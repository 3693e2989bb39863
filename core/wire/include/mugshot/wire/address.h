// The rule for a gRPC address that mugshotd listens on or a client dials.
#pragma once

#include <string_view>

#include "mugshot/core/status.h"

namespace mugshot::wire {

// OK when `address` names a port in 0..65535, or names none (a gRPC target
// such as "unix:/run/mugshot.sock" or "dns:///host" picks its own). The port
// is the decimal number after the last ':' that follows any "[v6]" bracket:
// "host:50051", "[::1]:0", "dns:///host:443". A port out of range, or one
// with anything but digits, is kInvalidArgument: gRPC itself would take it
// modulo 65536 and listen on, or dial, another port. Does not resolve the
// host.
Status ValidateAddress(std::string_view address);

}  // namespace mugshot::wire
