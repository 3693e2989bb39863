// mugshotd's access flags (--tls-cert, --tls-key, --tls-ca,
// --auth-token-file): registration, loading before anything listens, and
// the warnings about an exposed address. See docs/RELIABILITY.md "Access".
#pragma once

#include <grpcpp/security/server_credentials.h>

#include <CLI/CLI.hpp>
#include <memory>
#include <string>

#include "auth.h"
#include "mugshot/core/status.h"
#include "tls.h"

namespace mugshot::server {

struct AccessFlags {
  TlsFiles tls;
  std::string token_file;
};

// What the server listens and checks with. Plaintext and no authorizer when
// no flag is given.
struct AccessSettings {
  std::shared_ptr<grpc::ServerCredentials> credentials;
  std::shared_ptr<const Authorizer> authorizer;  // null: no token needed
  bool tls = false;
  bool mutual_tls = false;
};

// Adds the four flags to app (flags must outlive parsing) and the token
// file format to its footer.
void AddAccessFlags(CLI::App& app, AccessFlags* flags);

// Checks the flag combination (cert and key both or neither; --tls-ca needs
// them), reads and verifies the PEM files and the token file.
// kInvalidArgument with a message naming the flag, file (and line) on any
// problem; mugshotd then exits 1 without listening.
StatusOr<AccessSettings> LoadAccess(const AccessFlags& flags);

// spdlog warnings for a non-loopback host: plaintext (suggests --tls-cert),
// or TLS without --auth-token-file. Silent on loopback.
void WarnIfExposed(const std::string& host, const AccessSettings& settings);

// One info line describing the access settings.
void LogAccess(const AccessSettings& settings);

}  // namespace mugshot::server
