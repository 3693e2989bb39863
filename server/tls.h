// Transport security of mugshotd: TLS server credentials from PEM files
// (--tls-cert, --tls-key, optional --tls-ca for mutual TLS) and the
// loopback test behind the plaintext warning.
#pragma once

#include <grpcpp/security/server_credentials.h>

#include <memory>
#include <string>

#include "mugshot/core/status.h"

namespace mugshot::server {

struct TlsFiles {
  std::string cert;  // PEM certificate chain, leaf first
  std::string key;   // PEM private key of the leaf
  std::string ca;    // PEM CA bundle; non-empty = client certificates
                     // required and verified against it (mutual TLS)
};

// Reads the files and checks them before anything listens: each must be
// readable PEM of the right kind, and the key must belong to the leaf
// certificate. kInvalidArgument naming the flag and file otherwise.
// cert and key must both be set (the caller enforces "both or neither").
StatusOr<std::shared_ptr<grpc::ServerCredentials>> MakeServerCredentials(
    const TlsFiles& files);

// True for hosts only this machine can reach: localhost, 127.0.0.0/8 and
// ::1 (bracketed or not). Wildcards (0.0.0.0, [::]) and names are not.
bool IsLoopbackHost(const std::string& host);

}  // namespace mugshot::server
