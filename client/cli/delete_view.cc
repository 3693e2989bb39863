// `mugshot delete-view ID`: deletes one view by its id.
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

// The flags of delete-view, as CLI11 parses them.
struct DeleteViewFlags {
  int64_t id = 0;  // ID, required: the view id add-view printed
};

int DeleteViewCommand(const Globals& g, int64_t id) {
  auto client = mc::Client::Create(g.server, ClientOptionsOf(g));
  Status s = client->DeleteView(id);
  if (!s.ok()) {
    PrintServerError(g, "delete-view " + std::to_string(id), s);
    return kExitServer;
  }
  std::printf("deleted view %lld\n", static_cast<long long>(id));
  return kExitOk;
}

}  // namespace

Command MakeDeleteViewCommand(CLI::App* parent) {
  auto f = std::make_shared<DeleteViewFlags>();
  CLI::App* delv =
      parent->add_subcommand("delete-view", "Delete one view by id");
  delv->add_option("ID", f->id, "View id")->required();
  return {delv, [f](const Globals& g) { return DeleteViewCommand(g, f->id); }};
}

}  // namespace mugshot::cli
