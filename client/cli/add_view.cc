// `mugshot add-view`: stores training views of one object. Every input is
// read before the first upload, so an unparsable file uploads nothing.
#include <CLI/CLI.hpp>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "command.h"
#include "input_flags.h"
#include "mugshot/client/client.h"

namespace mugshot::cli {
namespace {

namespace fs = std::filesystem;
namespace mc = mugshot::client;
using internal::AdapterOptions;
using internal::ClientOptionsOf;
using internal::CollectInputs;
using internal::InputFlags;
using internal::InputSpec;
using internal::LoadInput;
using internal::PrintError;
using internal::PrintServerError;

// The flags of add-view, as CLI11 parses them.
struct AddViewFlags {
  std::string object;              // --object, required
  std::vector<std::string> files;  // FILE..., the views
  InputFlags input;                // --depth-image, --kind, codecs, ...
};

int AddViewCommand(const Globals& g, const std::string& object,
                   const std::vector<std::string>& files,
                   const InputFlags& flags) {
  if (object.empty()) {
    PrintError("add-view", "--object must not be empty");
    return kExitUsage;
  }
  std::vector<InputSpec> specs;
  mugshot::wire::Intrinsics k;
  if (!CollectInputs(files, flags, &specs, &k)) return kExitUsage;
  const mc::PclAdapterOptions options = AdapterOptions(flags);
  // Read everything first: an unparsable file is a usage error and nothing
  // is uploaded.
  std::vector<mc::CloudInput> clouds;
  for (const InputSpec& s : specs) {
    StatusOr<mc::CloudInput> c = LoadInput(s, options, k);
    if (!c.ok()) {
      PrintError("add-view", c.status().message());
      return kExitUsage;
    }
    clouds.push_back(std::move(*c));
  }
  auto client = mc::Client::Create(g.server, ClientOptionsOf(g));
  int rc = kExitOk;
  for (size_t i = 0; i < specs.size(); ++i) {
    StatusOr<mc::AddViewResult> r = client->AddView(
        object, clouds[i],
        {{"file", fs::path(specs[i].name).filename().string()}});
    if (!r.ok()) {
      PrintServerError(g, specs[i].name, r.status());
      rc = kExitServer;
      if (r.status().code() == StatusCode::kUnavailable) break;
      continue;
    }
    std::printf("%s: view %lld of '%s' %s\n", specs[i].name.c_str(),
                static_cast<long long>(r->view_id), object.c_str(),
                r->created ? "created" : "already stored (skipped)");
  }
  return rc;
}

}  // namespace

Command MakeAddViewCommand(CLI::App* parent) {
  auto f = std::make_shared<AddViewFlags>();
  CLI::App* add =
      parent->add_subcommand("add-view", "Store training views of an object");
  add->add_option("--object", f->object, "Object name")->required();
  add->add_option("FILE", f->files, ".pcd/.ply views");
  internal::AddInputFlags(add, &f->input, true);
  return {add, [f](const Globals& g) {
            return AddViewCommand(g, f->object, f->files, f->input);
          }};
}

}  // namespace mugshot::cli
