// `mugshot list`: the stored objects with their view counts and mean
// geometry, as a table or one JSON document.
#include <CLI/CLI.hpp>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <ctime>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "command.h"
#include "json_output.h"
#include "mugshot/client/client.h"

namespace mugshot::cli {
namespace {

namespace mc = mugshot::client;
using json = nlohmann::json;
using internal::ClientOptionsOf;
using internal::GeometryJson;
using internal::PrintJsonError;
using internal::PrintServerError;

// The flags of list, as CLI11 parses them.
struct ListFlags {
  bool json = false;  // --json: one JSON document instead of the table
};

// ISO 8601 in UTC, to the second: "2026-01-31T12:00:00Z".
std::string IsoTime(std::chrono::system_clock::time_point t) {
  const std::time_t tt = std::chrono::system_clock::to_time_t(t);
  std::tm tm{};
  gmtime_r(&tt, &tm);
  char buf[32];
  std::strftime(buf, sizeof(buf), "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

int ListCommand(const Globals& g, bool as_json) {
  auto client = mc::Client::Create(g.server, ClientOptionsOf(g));
  StatusOr<std::vector<mc::ObjectInfo>> r = client->ListObjects();
  if (!r.ok()) {
    PrintServerError(g, "list", r.status());
    if (as_json) PrintJsonError("list", r.status());
    return kExitServer;
  }
  if (as_json) {
    json objects = json::array();
    for (const mc::ObjectInfo& o : *r) {
      objects.push_back({{"name", o.name},
                         {"view_count", o.view_count},
                         {"mean_geometry", GeometryJson(o.mean_geometry)},
                         {"min_geometry", GeometryJson(o.min_geometry)},
                         {"max_geometry", GeometryJson(o.max_geometry)},
                         {"created", IsoTime(o.created)}});
    }
    std::printf("%s\n", json{{"objects", objects}}.dump().c_str());
    return kExitOk;
  }
  if (r->empty()) {
    std::printf("no objects\n");
    return kExitOk;
  }
  std::printf("%-24s %6s %9s %9s %9s  %s\n", "object", "views", "height",
              "major", "minor", "created (UTC)");
  uint64_t views = 0;
  for (const mc::ObjectInfo& o : *r) {
    std::printf("%-24s %6u %7.1fmm %7.1fmm %7.1fmm  %s\n", o.name.c_str(),
                o.view_count, 1000 * o.mean_geometry.height_m,
                1000 * o.mean_geometry.major_m, 1000 * o.mean_geometry.minor_m,
                IsoTime(o.created).c_str());
    views += o.view_count;
  }
  std::printf("%zu objects, %llu views (mean geometry)\n", r->size(),
              static_cast<unsigned long long>(views));
  return kExitOk;
}

}  // namespace

Command MakeListCommand(CLI::App* parent) {
  auto f = std::make_shared<ListFlags>();
  CLI::App* list = parent->add_subcommand("list", "List the stored objects");
  list->add_flag("--json", f->json, "Print one JSON document");
  return {list, [f](const Globals& g) { return ListCommand(g, f->json); }};
}

}  // namespace mugshot::cli
