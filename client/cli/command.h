// The shape every `mugshot` subcommand shares: a Make*Command that adds the
// subcommand and its flags to the CLI11 app and returns how to run it, and
// the global flags, exit codes and error printing the subcommands have in
// common. main() is a table of the Make*Command functions.
#pragma once

#include <chrono>
#include <functional>
#include <string>

#include "mugshot/client/client.h"
#include "mugshot/core/status.h"

namespace CLI {
class App;
}  // namespace CLI

namespace mugshot::cli {

// Exit codes of every subcommand (main.cc's comment lists them).
inline constexpr int kExitOk = 0;
inline constexpr int kExitServer = 1;
inline constexpr int kExitUsage = 2;

// The flags before (or, with fallthrough, after) the subcommand.
struct Globals {
  std::string server = "localhost:50051";  // --server HOST:PORT
  double timeout_s = 30.0;                 // --timeout, seconds per request
  // PEM files as given; LoadSecurity replaces them with their contents.
  std::string tls_ca;
  std::string tls_cert;
  std::string tls_key;
  std::string token_file;  // --token-file, a path
  std::string token;       // from token_file, else $MUGSHOT_TOKEN
};

// One registered subcommand. `app` belongs to the parent CLI::App; `run`
// owns the flags CLI11 writes into while parsing, so the Command must
// outlive the parse. run returns the process exit code and is called only
// when app->parsed().
struct Command {
  CLI::App* app = nullptr;
  std::function<int(const Globals&)> run;
};

// Each adds its subcommand to `parent` (in the order main lists them, which
// is the order of `mugshot --help`) and is defined in the file of that name.
Command MakeAddViewCommand(CLI::App* parent);     // add_view.cc
Command MakeBulkUploadCommand(CLI::App* parent);  // bulk_upload.cc
Command MakeClassifyCommand(CLI::App* parent);    // classify.cc
Command MakeListCommand(CLI::App* parent);        // list.cc
Command MakeDeleteCommand(CLI::App* parent);      // delete.cc
Command MakeDeleteViewCommand(CLI::App* parent);  // delete_view.cc
Command MakeInfoCommand(CLI::App* parent);        // info.cc
Command MakeHealthCommand(CLI::App* parent);      // health.cc
Command MakeSynthCommand(CLI::App* parent);       // synth.cc
Command MakeEvalCommand(CLI::App* parent);        // eval_command.cc

namespace internal {

// "mugshot: <what>: <reason>" on stderr.
void PrintError(const std::string& what, const std::string& reason);

// Why `path` cannot be read ("no such file", "is a directory", strerror),
// or "" when it can.
std::string ReadableError(const std::string& path);

// The --timeout deadline times `factor` (bulk-upload: per view), at least
// 1 ms.
std::chrono::milliseconds Timeout(const Globals& g, double factor = 1.0);

// The client's options from the global flags (after LoadSecurity).
client::ClientOptions ClientOptionsOf(const Globals& g);

// PrintError with the status, and a hint for a server that is down or a
// deadline that passed.
void PrintServerError(const Globals& g, const std::string& what,
                      const Status& s);

// The same failure as one JSON line on stdout, for --json scripts that
// read stdout only: {"error": "...", "code": "UNAVAILABLE"}.
void PrintJsonError(const std::string& what, const Status& s);

}  // namespace internal
}  // namespace mugshot::cli
