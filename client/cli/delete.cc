// `mugshot delete NAME`: deletes an object and its views.
#include <CLI/CLI.hpp>
#include <cstdint>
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

// The flags of delete, as CLI11 parses them.
struct DeleteFlags {
  std::string name;  // NAME, required: the object
};

int DeleteCommand(const Globals& g, const std::string& name) {
  auto client = mc::Client::Create(g.server, ClientOptionsOf(g));
  StatusOr<uint32_t> r = client->DeleteObject(name);
  if (!r.ok()) {
    PrintServerError(g, "delete " + name, r.status());
    return kExitServer;
  }
  std::printf("deleted '%s' (%u views)\n", name.c_str(), *r);
  return kExitOk;
}

}  // namespace

Command MakeDeleteCommand(CLI::App* parent) {
  auto f = std::make_shared<DeleteFlags>();
  CLI::App* del =
      parent->add_subcommand("delete", "Delete an object and its views");
  del->add_option("NAME", f->name, "Object name")->required();
  return {del, [f](const Globals& g) { return DeleteCommand(g, f->name); }};
}

}  // namespace mugshot::cli
