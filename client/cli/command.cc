// The error printing and client options the subcommands share (command.h).
#include "command.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <iostream>
#include <nlohmann/json.hpp>
#include <string>
#include <system_error>

namespace mugshot::cli::internal {

namespace fs = std::filesystem;
namespace mc = mugshot::client;

void PrintError(const std::string& what, const std::string& reason) {
  std::cerr << "mugshot: " << what << ": " << reason << "\n";
}

std::string ReadableError(const std::string& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) return "no such file";
  if (fs::is_directory(path, ec)) return "is a directory";
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (f == nullptr) return std::strerror(errno);
  std::fclose(f);
  return "";
}

std::chrono::milliseconds Timeout(const Globals& g, double factor) {
  const double ms = std::max(1.0, g.timeout_s * 1000.0 * factor);
  return std::chrono::milliseconds(static_cast<int64_t>(std::llround(ms)));
}

mc::ClientOptions ClientOptionsOf(const Globals& g) {
  mc::ClientOptions o;
  o.timeout = Timeout(g);
  o.tls.root_ca = g.tls_ca;
  o.tls.client_cert = g.tls_cert;
  o.tls.client_key = g.tls_key;
  o.bearer_token = g.token;
  return o;
}

void PrintServerError(const Globals& g, const std::string& what,
                      const Status& s) {
  std::string reason = s.ToString();
  if (s.code() == StatusCode::kUnavailable) {
    reason += " (is mugshotd running at " + g.server + "?)";
  } else if (s.code() == StatusCode::kDeadlineExceeded) {
    char after[64];
    std::snprintf(after, sizeof(after), " (after %g s; see --timeout)",
                  g.timeout_s);
    reason += after;
  }
  PrintError(what, reason);
}

void PrintJsonError(const std::string& what, const Status& s) {
  std::printf("%s\n", nlohmann::json{{"what", what},
                                     {"code", StatusCodeName(s.code())},
                                     {"error", s.message()}}
                          .dump()
                          .c_str());
}

}  // namespace mugshot::cli::internal
