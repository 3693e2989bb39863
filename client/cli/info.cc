// `mugshot info`: the server's version, settings and database, and its
// replication state when it is a replica.
#include <CLI/CLI.hpp>
#include <cstdio>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "command.h"
#include "mugshot/client/client.h"

namespace mugshot::cli {
namespace {

namespace mc = mugshot::client;
using json = nlohmann::json;
using internal::ClientOptionsOf;
using internal::PrintJsonError;
using internal::PrintServerError;

// The flags of info, as CLI11 parses them.
struct InfoFlags {
  bool json = false;  // --json: one JSON document instead of the lines
};

int InfoCommand(const Globals& g, bool as_json) {
  auto client = mc::Client::Create(g.server, ClientOptionsOf(g));
  StatusOr<mc::Info> r = client->GetInfo();
  if (!r.ok()) {
    PrintServerError(g, "info", r.status());
    if (as_json) PrintJsonError("info", r.status());
    return kExitServer;
  }
  const mc::Info& i = *r;
  if (as_json) {
    json settings = json::parse(i.descriptor_settings, nullptr, false);
    if (settings.is_discarded()) settings = i.descriptor_settings;
    json out{{"server", g.server},
             {"version", i.version},
             {"descriptor_settings", settings},
             {"metrics", i.metrics},
             {"stages", i.stages},
             {"object_count", i.object_count},
             {"view_count", i.view_count},
             {"database_bytes", i.database_bytes},
             {"database_path", i.database_path},
             {"max_message_bytes", i.max_message_bytes},
             {"change_seq", i.change_seq}};
    if (i.replica) {
      out["replica"] = {{"writer", i.replica->writer},
                        {"connected", i.replica->connected},
                        {"applied_seq", i.replica->applied_seq},
                        {"writer_seq", i.replica->writer_seq},
                        {"lag_changes", i.replica->lag_changes},
                        {"last_contact_ms_ago", i.replica->last_contact_ms_ago},
                        {"last_error", i.replica->last_error}};
    }
    std::printf("%s\n", out.dump().c_str());
    return kExitOk;
  }
  auto join = [](const std::vector<std::string>& v) {
    std::string s;
    for (const std::string& x : v) s += (s.empty() ? "" : ", ") + x;
    return s;
  };
  std::printf("server:       %s\n", g.server.c_str());
  std::printf("version:      %s\n", i.version.c_str());
  std::printf("objects:      %u\n", i.object_count);
  std::printf("views:        %llu\n",
              static_cast<unsigned long long>(i.view_count));
  std::printf("database:     %s (%.1f MB)\n", i.database_path.c_str(),
              i.database_bytes / 1e6);
  std::printf("metrics:      %s\n", join(i.metrics).c_str());
  std::printf("stages:       %s\n", join(i.stages).c_str());
  std::printf("max message:  %llu bytes\n",
              static_cast<unsigned long long>(i.max_message_bytes));
  std::printf("descriptors:  %s\n", i.descriptor_settings.c_str());
  std::printf("change seq:   %llu\n",
              static_cast<unsigned long long>(i.change_seq));
  if (i.replica) {
    const mc::Info::Replica& r = *i.replica;
    std::printf(
        "replica of:   %s (%s), applied seq %llu, writer seq %llu, "
        "lag %llu changes, last contact %llu ms ago\n",
        r.writer.c_str(), r.connected ? "connected" : "disconnected",
        static_cast<unsigned long long>(r.applied_seq),
        static_cast<unsigned long long>(r.writer_seq),
        static_cast<unsigned long long>(r.lag_changes),
        static_cast<unsigned long long>(r.last_contact_ms_ago));
    if (!r.last_error.empty()) {
      std::printf("replica error: %s\n", r.last_error.c_str());
    }
  }
  return kExitOk;
}

}  // namespace

Command MakeInfoCommand(CLI::App* parent) {
  auto f = std::make_shared<InfoFlags>();
  CLI::App* info =
      parent->add_subcommand("info", "Show server and database info");
  info->add_flag("--json", f->json, "Print one JSON document");
  return {info, [f](const Globals& g) { return InfoCommand(g, f->json); }};
}

}  // namespace mugshot::cli
