// `mugshot health`: the grpc.health.v1 check; exits 0 when SERVING.
#include <CLI/CLI.hpp>
#include <cstdio>
#include <memory>
#include <string>

#include "command.h"
#include "mugshot/client/client.h"

namespace mugshot::cli {
namespace {

namespace mc = mugshot::client;
using internal::ClientOptionsOf;
using internal::PrintServerError;

// The flags of health, as CLI11 parses them.
struct HealthFlags {
  std::string service;  // --service; "" = the server as a whole
};

int HealthCommand(const Globals& g, const std::string& service) {
  auto client = mc::Client::Create(g.server, ClientOptionsOf(g));
  StatusOr<mc::HealthStatus> r = client->CheckHealth(service);
  if (!r.ok()) {
    PrintServerError(g, "health", r.status());
    return kExitServer;
  }
  std::printf("%s\n", mc::HealthStatusName(*r));
  return *r == mc::HealthStatus::kServing ? kExitOk : kExitServer;
}

}  // namespace

Command MakeHealthCommand(CLI::App* parent) {
  auto f = std::make_shared<HealthFlags>();
  CLI::App* health = parent->add_subcommand(
      "health", "grpc.health.v1 check (exit 0 if SERVING)");
  health->add_option("--service", f->service, "Service name ('' = server)");
  return {health,
          [f](const Globals& g) { return HealthCommand(g, f->service); }};
}

}  // namespace mugshot::cli
