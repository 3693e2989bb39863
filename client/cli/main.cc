// mugshot - command-line client of mugshotd. This file holds the global
// flags, the reading of their TLS and token files, and the table of
// subcommands; each subcommand is a Make*Command in its own file
// (command.h).
//
// Exit codes: 0 success; 1 the server failed or refused a request (including
// "not found" and "server down"); 2 usage error (bad flags, an unreadable or
// unparsable input file). Errors go to stderr as "mugshot: <what>: <reason>".
#include <grpc/support/log.h>

#include <CLI/CLI.hpp>
#include <cstdlib>
#include <fstream>
#include <ios>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "command.h"

namespace {

using mugshot::cli::Command;
using mugshot::cli::Globals;
using mugshot::cli::kExitOk;
using mugshot::cli::kExitUsage;
using mugshot::cli::internal::PrintError;
using mugshot::cli::internal::ReadableError;

constexpr const char* kFooter = R"(Inputs:
  FILE is a .pcd or .ply point cloud. An organized cloud (height > 1) is sent
  as a compressed RGB-D frame and read as a scene; an unorganized cloud is sent
  as a packed cluster and the server decides whether it is a scene or a single
  object (override with --kind). Extra PCD fields (normals, ...) are ignored.
  FILE may also be an object crop, <view>_crop.png beside <view>_depthcrop.png
  (16-bit, mm), <view>_maskcrop.png and <view>_loc.txt ("x0,y0", the crop's
  corner in the 640x480 frame), as the Washington RGB-D Object Dataset keeps
  its views (intrinsics: its Kinect's, f = 570.3, centre 320,240): the masked
  object is sent as a cluster, with the plane it stands on when the pixels
  around the mask show one, or with --kind scene the whole crop as a frame
  that the server segments.
  An RGB-D image pair is given with
    --depth-image D.png|D.tiff   16-bit depth counts (0 = no return)
    --color-image C.png|.tiff|.jpg  registered colour, same size (optional)
    --intrinsics fx,fy,cx,cy     pinhole intrinsics of the depth camera
    --depth-unit 0.001           metres per depth count (default: 1 mm)
  e.g. mugshot classify --depth-image d.tiff --color-image c.tiff \
         --intrinsics 525,525,320,240

bulk-upload DIR expects DIR/<object name>/<view>.pcd|.ply|_crop.png; other
files are ignored. Re-running it is safe: views the server already stores (same
content) are skipped and counted as such.

Security: --tls-ca CA.pem talks TLS to a mugshotd started with --tls-cert
(add --tls-cert/--tls-key when it requires client certificates, --tls-ca on
the server); --token-file FILE sends the token in FILE as
"authorization: Bearer <token>" (mugshotd --auth-token-file).

Environment: MUGSHOT_SERVER sets the default of --server; MUGSHOT_TOKEN is
the token when --token-file is not given.
Exit codes: 0 success, 1 server error (or server unreachable), 2 usage error
(bad flags, unreadable or unparsable input file).)";

// The flags every subcommand takes; they write into *g, which must outlive
// the parse.
void AddGlobalFlags(CLI::App* app, Globals* g) {
  app->add_option("--server", g->server, "mugshotd address HOST:PORT")
      ->envname("MUGSHOT_SERVER")
      ->capture_default_str();
  app->add_option("--timeout", g->timeout_s,
                  "Deadline of each request in seconds (bulk-upload: per view)")
      ->check([](const std::string& a) -> std::string {
        char* end = nullptr;
        const double v = std::strtod(a.c_str(), &end);
        if (end == a.c_str() || *end != '\0' || !(v > 0.0 && v <= 86400.0)) {
          return "must be a number of seconds in (0, 86400], got " +
                 a.substr(0, 40);
        }
        return {};
      })
      ->capture_default_str();
  app->add_option("--tls-ca", g->tls_ca,
                  "Use TLS; PEM CA certificates that verify mugshotd");
  app->add_option("--tls-cert", g->tls_cert,
                  "Use TLS with this PEM client certificate (mutual TLS)");
  app->add_option("--tls-key", g->tls_key, "PEM private key of --tls-cert");
  app->add_option("--token-file", g->token_file,
                  "File holding the bearer token (default: $MUGSHOT_TOKEN)");
}

// Reads the --tls-* files and the token before any request, so that a typo
// is a usage error rather than a failure on the first call. Prints the
// problem and returns false.
bool LoadSecurity(Globals* g) {
  if (g->tls_cert.empty() != g->tls_key.empty()) {
    PrintError("--tls-cert", "--tls-cert and --tls-key go together");
    return false;
  }
  for (auto [flag, value] : {std::pair{"--tls-ca", &g->tls_ca},
                             std::pair{"--tls-cert", &g->tls_cert},
                             std::pair{"--tls-key", &g->tls_key}}) {
    if (value->empty()) continue;
    std::ifstream in(*value, std::ios::binary);
    std::ostringstream text;
    if (in) text << in.rdbuf();
    if (!in || text.str().find("-----BEGIN") == std::string::npos) {
      const std::string err = ReadableError(*value);
      PrintError(flag, *value + ": " + (err.empty() ? "not a PEM file" : err));
      return false;
    }
    *value = text.str();
  }
  if (!g->token_file.empty()) {
    std::ifstream in(g->token_file, std::ios::binary);
    std::ostringstream text;
    if (in) text << in.rdbuf();
    if (!in) {
      PrintError("--token-file",
                 g->token_file + ": " + ReadableError(g->token_file));
      return false;
    }
    g->token = text.str();
  } else if (const char* env = std::getenv("MUGSHOT_TOKEN")) {
    g->token = env;
  }
  // A trailing newline (echo ... > file) is not part of the token.
  const auto space = [](char c) {
    return c == ' ' || c == '\t' || c == '\r' || c == '\n';
  };
  while (!g->token.empty() && space(g->token.back())) g->token.pop_back();
  size_t start = 0;
  while (start < g->token.size() && space(g->token[start])) ++start;
  g->token.erase(0, start);
  if (!g->token_file.empty() && g->token.empty()) {
    PrintError("--token-file", g->token_file + ": empty");
    return false;
  }
  return true;
}

// CLI11 reports an unknown command as "a subcommand is required"; this names
// it. The command is the first argument that is neither an option nor the
// value of a global option that takes one (CLI11's own options say which do).
// Prints the problem and returns false.
bool CheckCommandName(CLI::App* app, int argc, char** argv) {
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a.empty()) continue;
    if (a[0] == '-') {
      const CLI::Option* opt = app->get_option_no_throw(a);
      if (opt != nullptr && opt->get_items_expected_min() > 0) ++i;  // value
      continue;
    }
    bool known = false;
    for (const CLI::App* sub :
         app->get_subcommands([](CLI::App*) { return true; })) {
      known = known || sub->check_name(a);
    }
    if (!known) {
      PrintError(a, "unknown command (see mugshot --help)");
      return false;
    }
    break;
  }
  return true;
}

}  // namespace

// gRPC's own log lines (e.g. "E1221 ... ssl_transport_security.cc ...
// certificate verify failed") would reach the user before, and beside, the
// CLI's message about the same failure; the CLI reports every failure
// itself. GRPC_VERBOSITY or GRPC_TRACE in the environment keep them.
void QuietGrpcLog(gpr_log_func_args*) {}

int main(int argc, char** argv) {
  if (std::getenv("GRPC_VERBOSITY") == nullptr &&
      std::getenv("GRPC_TRACE") == nullptr) {
    gpr_set_log_function(QuietGrpcLog);
  }
  CLI::App app{
      "mugshot - client of the mugshotd 3D object recognition service"};
  app.footer(kFooter);
  app.require_subcommand(1);
  // Global flags may also follow the subcommand.
  app.fallthrough();

  Globals g;
  AddGlobalFlags(&app, &g);
  // In the order `mugshot --help` lists them.
  namespace cli = mugshot::cli;
  const std::vector<Command> commands = {
      cli::MakeAddViewCommand(&app),  cli::MakeBulkUploadCommand(&app),
      cli::MakeClassifyCommand(&app), cli::MakeListCommand(&app),
      cli::MakeDeleteCommand(&app),   cli::MakeDeleteViewCommand(&app),
      cli::MakeInfoCommand(&app),     cli::MakeHealthCommand(&app),
      cli::MakeSynthCommand(&app),    cli::MakeEvalCommand(&app),
  };

  if (!CheckCommandName(&app, argc, argv)) return kExitUsage;

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int rc = app.exit(e);  // prints help or the error
    return rc == 0 ? kExitOk : kExitUsage;
  }

  if (!LoadSecurity(&g)) return kExitUsage;

  for (const Command& c : commands) {
    if (c.app->parsed()) return c.run(g);
  }
  return kExitUsage;
}
