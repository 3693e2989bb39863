#include "auth.h"

#include <openssl/crypto.h>
#include <openssl/sha.h>
#include <spdlog/spdlog.h>

#include <cctype>
#include <cerrno>
#include <cstring>
#include <fstream>
#include <sstream>

#include "status_util.h"
#include "text.h"

namespace mugshot::server {
namespace {

constexpr std::size_t kMinTokenLength = 16;
constexpr std::size_t kMaxTokenLength = 512;

bool IsSpace(char c) { return c == ' ' || c == '\t' || c == '\r'; }

std::string_view Trim(std::string_view s) {
  while (!s.empty() && IsSpace(s.front())) s.remove_prefix(1);
  while (!s.empty() && IsSpace(s.back())) s.remove_suffix(1);
  return s;
}

// Printable ASCII except space: what an HTTP/2 header value carries without
// escaping, and what survives copy and paste.
bool IsTokenChar(char c) { return c > 0x20 && c < 0x7f; }

bool EqualsIgnoreCase(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) return false;
  for (std::size_t i = 0; i < a.size(); ++i) {
    if (std::tolower(static_cast<unsigned char>(a[i])) !=
        std::tolower(static_cast<unsigned char>(b[i]))) {
      return false;
    }
  }
  return true;
}

}  // namespace

Authorizer::Digest Authorizer::Hash(std::string_view token) {
  Digest d{};
  SHA256(reinterpret_cast<const unsigned char*>(token.data()), token.size(),
         d.data());
  return d;
}

std::size_t Authorizer::count(Access role) const {
  std::size_t n = 0;
  for (const Entry& e : entries_) n += e.role == role ? 1 : 0;
  return n;
}

StatusOr<Authorizer> Authorizer::Parse(std::string_view text,
                                       const std::string& source) {
  Authorizer auth;
  std::size_t line_no = 0;
  while (!text.empty()) {
    ++line_no;
    const std::size_t eol = text.find('\n');
    std::string_view line = Trim(text.substr(0, eol));
    text = eol == std::string_view::npos ? std::string_view()
                                         : text.substr(eol + 1);
    if (line.empty() || line.front() == '#') continue;
    const auto bad = [&](const std::string& why) {
      return InvalidArgumentError(source + ":" + std::to_string(line_no) +
                                  ": " + why);
    };
    std::size_t sep = 0;
    while (sep < line.size() && !IsSpace(line[sep])) ++sep;
    const std::string_view role = line.substr(0, sep);
    const std::string_view token = Trim(line.substr(sep));
    Access access;
    if (role == "read") {
      access = Access::kRead;
    } else if (role == "write") {
      access = Access::kWrite;
    } else {
      return bad("expected `read <token>` or `write <token>`, got role '" +
                 std::string(role.substr(0, 16)) + "'");
    }
    if (token.empty())
      return bad("role '" + std::string(role) + "' has no token");
    for (char c : token) {
      if (IsSpace(c)) {
        return bad("more than one token on the line (tokens hold no spaces)");
      }
      if (!IsTokenChar(c)) {
        return bad("token holds a character that is not printable ASCII");
      }
    }
    if (token.size() < kMinTokenLength || token.size() > kMaxTokenLength) {
      return bad("token is " + std::to_string(token.size()) + " characters; " +
                 std::to_string(kMinTokenLength) + " to " +
                 std::to_string(kMaxTokenLength) + " are allowed");
    }
    const Digest digest = Hash(token);
    for (const Entry& e : auth.entries_) {
      if (e.digest == digest) {
        return bad("token appears twice (each token has one role)");
      }
    }
    auth.entries_.push_back({digest, access});
  }
  if (auth.entries_.empty()) {
    return InvalidArgumentError(source +
                                ": no tokens (expected lines of "
                                "`read <token>` or `write <token>`)");
  }
  return auth;
}

StatusOr<Authorizer> Authorizer::FromFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    return InvalidArgumentError("cannot read token file " + path + ": " +
                                std::strerror(errno));
  }
  std::ostringstream text;
  text << in.rdbuf();
  if (in.bad()) {
    return InvalidArgumentError("cannot read token file " + path);
  }
  return Parse(text.str(), path);
}

Status Authorizer::Check(const Metadata& client_metadata, Access access) const {
  const auto [first, last] = client_metadata.equal_range("authorization");
  if (first == last) {
    return Status(StatusCode::kUnauthenticated,
                  "this server requires a token: send the metadata "
                  "'authorization: Bearer <token>'");
  }
  if (std::next(first) != last) {
    return Status(StatusCode::kUnauthenticated,
                  "more than one authorization metadata entry");
  }
  const std::string_view value(first->second.data(), first->second.size());
  constexpr std::string_view kScheme = "bearer";
  if (value.size() <= kScheme.size() ||
      !EqualsIgnoreCase(value.substr(0, kScheme.size()), kScheme) ||
      !IsSpace(value[kScheme.size()])) {
    return Status(StatusCode::kUnauthenticated,
                  "authorization metadata is not 'Bearer <token>'");
  }
  const Digest presented = Hash(Trim(value.substr(kScheme.size())));
  // No early exit: every entry is compared, in constant time each.
  bool known = false;
  bool may_write = false;
  for (const Entry& e : entries_) {
    const bool match =
        CRYPTO_memcmp(e.digest.data(), presented.data(), presented.size()) == 0;
    known |= match;
    may_write |= match & (e.role == Access::kWrite);
  }
  if (!known) {
    return Status(StatusCode::kUnauthenticated, "unknown token");
  }
  if (access == Access::kWrite && !may_write) {
    return Status(StatusCode::kPermissionDenied,
                  "a read token may not change the database (this RPC needs "
                  "a write token)");
  }
  return OkStatus();
}

Denial CheckAccess(const Authorizer* authorizer,
                   grpc::CallbackServerContext* ctx, Access access,
                   const char* method) {
  if (authorizer == nullptr) return Denial();
  const Status s = authorizer->Check(ctx->client_metadata(), access);
  if (s.ok()) return Denial();
  spdlog::info("{} peer={} ({} access) -> {}: {}", method,
               Printable(ctx->peer()), AccessName(access),
               StatusCodeName(s.code()), Printable(s.message(), 512));
  return Denial(ctx, ToGrpcStatus(s));
}

Denial CheckAccess(const AuthorizerSlot* slot, grpc::CallbackServerContext* ctx,
                   Access access, const char* method) {
  if (slot == nullptr) return Denial();
  const std::shared_ptr<const Authorizer> current = slot->Get();
  return CheckAccess(current.get(), ctx, access, method);
}

}  // namespace mugshot::server
