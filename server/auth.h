// Bearer-token access control for mugshotd (--auth-token-file).
//
// The token file (kTokenFileHelp) lists `<role> <token>` lines; role `read`
// may call the RPCs that change nothing (Classify, ListObjects, GetInfo,
// WatchViews), role `write` may also change the database (AddView,
// AddViews, DeleteObject, DeleteView). Clients send the metadata
// `authorization: Bearer <token>`. grpc.health.v1 and server reflection are
// other services and are not checked, so probes keep working.
//
// Every handler of the service starts with one line:
//
//   if (auto denied = CheckAccess(auth, ctx, Access::kWrite, "AddView"))
//     return denied;
//
// which finishes a refused call at once (UNAUTHENTICATED or
// PERMISSION_DENIED) on gRPC's thread, before any parsing, pool slot or
// database work, so a refused write changes nothing.
#pragma once

#include <grpcpp/grpcpp.h>

#include <array>
#include <cstddef>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <string_view>
#include <type_traits>
#include <utility>
#include <vector>

#include "mugshot/core/status.h"

namespace mugshot::server {

// What an RPC needs. kWrite implies kRead.
enum class Access { kRead, kWrite };

inline const char* AccessName(Access a) {
  return a == Access::kWrite ? "write" : "read";
}

// For --help and docs/RELIABILITY.md.
inline constexpr const char* kTokenFileHelp =
    "Token file (--auth-token-file): one token per line as `<role> <token>`,\n"
    "role `read` (Classify, ListObjects, GetInfo, WatchViews) or `write`\n"
    "(also AddView, AddViews, DeleteObject, DeleteView). A token is 16 to\n"
    "512 printable ASCII characters without spaces (e.g. `openssl rand -hex\n"
    "32`). `#` starts a comment line; blank lines are ignored; a token may\n"
    "appear once. Clients send `authorization: Bearer <token>`. A file with\n"
    "no token or with a bad line stops mugshotd (exit 1) naming the line.\n"
    "SIGHUP re-reads the file (token rotation without a restart); if it no\n"
    "longer parses, the tokens in force stay and the error is logged.\n";

// An immutable set of tokens with their roles. Only SHA-256 digests of the
// tokens are kept, and a presented token is compared with every digest in
// constant time, so neither the content nor the length of a valid token
// leaks through timing. Copyable; thread-safe (const after construction).
class Authorizer {
 public:
  // gRPC's view of the client metadata (keys are lower case).
  using Metadata = std::multimap<grpc::string_ref, grpc::string_ref>;

  // Parses token-file text. `source` names it in errors ("FILE:LINE: ...").
  // kInvalidArgument on a bad line, a duplicate token or no token at all.
  static StatusOr<Authorizer> Parse(std::string_view text,
                                    const std::string& source);
  // Reads and parses a file; an unreadable file is kInvalidArgument too.
  static StatusOr<Authorizer> FromFile(const std::string& path);

  // OK when the metadata carries exactly one `authorization: Bearer <token>`
  // whose token is known and whose role allows `access`.
  // kUnauthenticated: no, several, or a malformed authorization entry, or an
  // unknown token. kPermissionDenied: a read token asking for kWrite.
  // The token never appears in the message.
  Status Check(const Metadata& client_metadata, Access access) const;

  std::size_t read_tokens() const { return count(Access::kRead); }
  std::size_t write_tokens() const { return count(Access::kWrite); }

 private:
  using Digest = std::array<unsigned char, 32>;
  struct Entry {
    Digest digest;
    Access role;
  };
  static Digest Hash(std::string_view token);
  std::size_t count(Access role) const;

  std::vector<Entry> entries_;
};

namespace internal {

// A reactor that does nothing but finish the call with a fixed status and
// delete itself when gRPC is done with it.
template <typename Reactor>
class FinishedReactor final : public Reactor {
 public:
  explicit FinishedReactor(grpc::Status status) {
    this->Finish(std::move(status));
  }
  void OnDone() override { delete this; }
};

}  // namespace internal

// The outcome of CheckAccess: empty (false) when the call may proceed.
// A refusal converts to whatever reactor type the handler returns (unary,
// client-, server- or bidi-streaming) and finishes the call with its status
// on that conversion, which must therefore happen once, by `return denied;`.
class Denial {
 public:
  Denial() = default;
  Denial(grpc::CallbackServerContext* ctx, grpc::Status status)
      : ctx_(ctx), status_(std::move(status)) {}

  explicit operator bool() const { return ctx_ != nullptr; }

  template <typename R, typename = std::enable_if_t<std::is_base_of_v<
                            grpc::internal::ServerReactor, R>>>
  operator R*() {  // NOLINT(google-explicit-constructor): `return denied;`
    if constexpr (std::is_same_v<R, grpc::ServerUnaryReactor>) {
      grpc::ServerUnaryReactor* reactor = ctx_->DefaultReactor();
      reactor->Finish(status_);
      return reactor;
    } else {
      return new internal::FinishedReactor<R>(status_);
    }
  }

 private:
  grpc::CallbackServerContext* ctx_ = nullptr;
  grpc::Status status_;
};

// The Authorizer in force, replaceable while the server runs: SIGHUP makes
// mugshotd re-read --auth-token-file and Set the result (a file that does
// not parse keeps the old tokens). Ownership: shares the Authorizers it
// hands out, so a call keeps checking against the set it read even when a
// reload replaces it meanwhile. Thread-safety: Get and Set may be called
// concurrently from any thread.
class AuthorizerSlot {
 public:
  explicit AuthorizerSlot(std::shared_ptr<const Authorizer> authorizer)
      : current_(std::move(authorizer)) {}
  std::shared_ptr<const Authorizer> Get() const {
    std::lock_guard lock(mu_);
    return current_;
  }
  void Set(std::shared_ptr<const Authorizer> authorizer) {
    std::lock_guard lock(mu_);
    current_ = std::move(authorizer);
  }

 private:
  mutable std::mutex mu_;
  std::shared_ptr<const Authorizer> current_;
};

// A null authorizer (no --auth-token-file) allows everything. A refusal is
// logged (method, peer, code; never the token).
Denial CheckAccess(const Authorizer* authorizer,
                   grpc::CallbackServerContext* ctx, Access access,
                   const char* method);
// The same against the slot's current authorizer; a null slot allows
// everything.
Denial CheckAccess(const AuthorizerSlot* slot, grpc::CallbackServerContext* ctx,
                   Access access, const char* method);

}  // namespace mugshot::server
