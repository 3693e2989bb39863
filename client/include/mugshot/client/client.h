// mugshot::client::Client - the C++ client of the mugshotd recognition
// service. Robot software links it without the server's dependencies: no
// PCL, SQLite, FLANN or protobuf headers appear here (the generated stubs
// live behind a pimpl). For PCL clouds see pcl_adapter.h (optional).
//
//   auto client = mugshot::client::Client::Create("localhost:50051");
//   auto result = client->Classify(cloud_input);
//   if (!result.ok()) { ... result.status() ... }
//
// Every call carries a deadline (ClientOptions::timeout unless overridden
// per call) and fails fast with kUnavailable when the server is down: the
// client does not wait for the channel to become ready. gRPC status codes are
// returned unchanged as mugshot::Status codes (they match one to one).
//
// A server run with --tls-cert / --auth-token-file needs ClientOptions::tls
// (its CA) and ClientOptions::bearer_token (docs/RELIABILITY.md, "Access").
#pragma once

#include <chrono>
#include <cstddef>
#include <memory>
#include <string>
#include <vector>

#include "mugshot/client/types.h"
#include "mugshot/core/status.h"

namespace grpc {
class ChannelInterface;
}  // namespace grpc

namespace mugshot::client {

// Transport security of Client::Create. Each PEM field holds either the PEM
// text itself (it contains "-----BEGIN") or the path of a file holding it.
struct TlsOptions {
  // TLS is used when this is true or any PEM field below is set.
  bool enabled = false;
  // CA certificates that verify the server; empty: the system's roots.
  std::string root_ca;
  // Client certificate chain and its unencrypted private key, for a server
  // that requires mutual TLS (mugshotd --tls-ca). Both or neither.
  std::string client_cert;
  std::string client_key;
  // Name expected in the server certificate instead of the target's host
  // (tests, or reaching a server by IP whose certificate names a host).
  std::string server_name_override;

  bool active() const {
    return enabled || !root_ca.empty() || !client_cert.empty() ||
           !client_key.empty();
  }
};

struct ClientOptions {
  std::chrono::milliseconds timeout{30'000};  // deadline of every call
  // Largest reply accepted; Classify replies with point indices can be big.
  int max_receive_message_bytes = 64 << 20;
  // Used by Create only (an injected channel brings its own credentials).
  TlsOptions tls;
  // Sent as "authorization: Bearer <token>" on every call, injected channel
  // or not (mugshotd --auth-token-file). Empty: no authorization metadata.
  // It travels in the clear unless the channel uses TLS.
  std::string bearer_token;
};

// A CloudInput compressed for the wire once (Client::Encode), so that one
// frame can be classified many times (several settings of it, a load
// generator) without paying the depth and colour compression on each call
// (~2 ms of CPU for a VGA frame). Immutable and cheap to copy (the encoded
// bytes are shared); safe to use from many threads at once. A
// default-constructed one holds nothing (Classify: kInvalidArgument).
class EncodedCloud {
 public:
  EncodedCloud();
  ~EncodedCloud();
  EncodedCloud(const EncodedCloud&);
  EncodedCloud& operator=(const EncodedCloud&);
  EncodedCloud(EncodedCloud&&) noexcept;
  EncodedCloud& operator=(EncodedCloud&&) noexcept;
  bool empty() const { return impl_ == nullptr; }
  // Size of the encoded message (what Classify sends, options aside).
  std::size_t bytes() const;

 private:
  friend class Client;
  struct Impl;
  std::shared_ptr<const Impl> impl_;
};

// Thread-safe: one Client may be shared by many threads (gRPC stubs are).
// Movable, not copyable. The channel is shared with the caller and outlives
// every call in flight.
class Client {
 public:
  // channel must not be null.
  explicit Client(std::shared_ptr<grpc::ChannelInterface> channel,
                  ClientOptions options = {});
  // A channel to "host:port" (what mugshotd listens on): TLS when
  // options.tls.active(), else plaintext. Never fails: connection problems
  // surface as kUnavailable on the first call, and TLS files that cannot be
  // read (or a cert without its key), and a port outside 0..65535
  // (wire::ValidateAddress), make every call return that kInvalidArgument.
  // Use Connect to see such errors up front.
  static std::unique_ptr<Client> Create(const std::string& target,
                                        ClientOptions options = {});
  // Like Create, but a TLS file problem or a bad port is returned here
  // (kInvalidArgument naming it) instead of on every call.
  static StatusOr<std::unique_ptr<Client>> Connect(const std::string& target,
                                                   ClientOptions options = {});
  ~Client();
  Client(Client&&) noexcept;
  Client& operator=(Client&&) noexcept;
  Client(const Client&) = delete;
  Client& operator=(const Client&) = delete;

  // Recognises every object of a scene (or the single object of a cluster).
  // An empty scene gives zero objects, not an error.
  StatusOr<ClassifyResult> Classify(const CloudInput& cloud,
                                    const ClassifyOptions& options = {},
                                    const CallOptions& call = {}) const;
  // The same request, from a cloud encoded beforehand: the same result.
  StatusOr<ClassifyResult> Classify(const EncodedCloud& cloud,
                                    const ClassifyOptions& options = {},
                                    const CallOptions& call = {}) const;
  // Encodes `cloud` as Classify sends it; the errors Classify would return
  // for it before any network traffic (kInvalidArgument). Needs no server.
  static StatusOr<EncodedCloud> Encode(const CloudInput& cloud);

  // Stores one training view of `object`. Uploading identical content twice
  // stores it once (created = false, same view_id).
  StatusOr<AddViewResult> AddView(
      const std::string& object, const CloudInput& cloud,
      const std::map<std::string, std::string>& metadata = {},
      const CallOptions& call = {}) const;

  // Bulk upload over one client stream. `next` fills *out and returns true,
  // or returns false at the end; it runs on the calling thread, so views are
  // encoded one at a time and never all held in memory. `progress` (may be
  // empty) runs after each view is written. Each view is committed on its own
  // by the server: a bad view is counted in BulkResult::failed, it does not
  // fail the call. A local encoding failure aborts the stream and returns
  // that error (views already sent stay stored). The deadline covers the
  // whole stream: pass a CallOptions::timeout sized for the upload.
  StatusOr<BulkResult> AddViews(const std::function<bool(ViewUpload* out)>& next,
                                const ProgressCallback& progress = {},
                                const CallOptions& call = {}) const;
  StatusOr<BulkResult> AddViews(const std::vector<ViewUpload>& views,
                                const ProgressCallback& progress = {},
                                const CallOptions& call = {}) const;

  // Objects by name.
  StatusOr<std::vector<ObjectInfo>> ListObjects(
      const CallOptions& call = {}) const;
  // kNotFound when there is no such object. Returns the views deleted.
  StatusOr<uint32_t> DeleteObject(const std::string& name,
                                  const CallOptions& call = {}) const;
  // kNotFound when there is no such view.
  Status DeleteView(int64_t view_id, const CallOptions& call = {}) const;
  StatusOr<Info> GetInfo(const CallOptions& call = {}) const;
  // grpc.health.v1.Health/Check; service "" is the whole server.
  StatusOr<HealthStatus> CheckHealth(const std::string& service = "",
                                     const CallOptions& call = {}) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace mugshot::client
