// Running real binaries from integration tests: a mugshotd on an ephemeral
// port (ServerProcess) and one-shot commands with captured output
// (RunProcess). POSIX only. Not thread-safe: use each object from one thread.
//
//   ServerProcess server;
//   ASSERT_TRUE(server.Start(tmp / "t.db")) << server.log();
//   ... connect to server.address() ...
//   EXPECT_EQ(server.Stop(), 0);  // SIGTERM, then the exit code
#pragma once

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <map>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

extern char** environ;

namespace mugshot::testing {

// A fresh directory under $TMPDIR (or /tmp), removed with its contents when
// the object dies.
class TempDir {
 public:
  TempDir() {
    const char* base = std::getenv("TMPDIR");
    std::string tmpl = std::string(base && *base ? base : "/tmp") +
                       "/mugshot-test-XXXXXX";
    std::vector<char> buf(tmpl.begin(), tmpl.end());
    buf.push_back('\0');
    if (mkdtemp(buf.data()) != nullptr) path_ = buf.data();
  }
  ~TempDir() {
    std::error_code ec;
    if (!path_.empty()) std::filesystem::remove_all(path_, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
};

// Exit code of a waitpid status; 128 + signal when killed by a signal.
inline int ExitCodeOf(int wait_status) {
  if (WIFEXITED(wait_status)) return WEXITSTATUS(wait_status);
  if (WIFSIGNALED(wait_status)) return 128 + WTERMSIG(wait_status);
  return -1;
}

namespace internal {

// environ with `set` applied; a nullopt value removes the variable.
inline std::vector<std::string> MakeEnv(
    const std::map<std::string, std::optional<std::string>>& set) {
  std::vector<std::string> env;
  for (char** e = environ; e != nullptr && *e != nullptr; ++e) {
    const std::string kv = *e;
    const std::string key = kv.substr(0, kv.find('='));
    if (set.count(key) == 0) env.push_back(kv);
  }
  for (const auto& [k, v] : set) {
    if (v) env.push_back(k + "=" + *v);
  }
  return env;
}

inline std::vector<char*> CStrings(std::vector<std::string>& v) {
  std::vector<char*> out;
  for (std::string& s : v) out.push_back(s.data());
  out.push_back(nullptr);
  return out;
}

}  // namespace internal

struct ProcessResult {
  int exit_code = -1;  // 128 + signal if killed; -1 if it could not start
  std::string out;     // stdout
  std::string err;     // stderr
};

// Sends `signal` to the process once `needle` first appears on its stderr.
struct SignalOnStderr {
  std::string needle;
  int signal = SIGINT;
};

// Runs argv[0] (a path) with stdin from /dev/null, capturing stdout and
// stderr, and waits for it. env overrides the inherited environment (nullopt
// unsets). Kills the process after `timeout` so a hang fails the test
// instead of the whole CTest run. signal_on (optional) interrupts it
// mid-run.
inline ProcessResult RunProcess(
    std::vector<std::string> argv,
    const std::map<std::string, std::optional<std::string>>& env = {},
    std::chrono::seconds timeout = std::chrono::seconds(300),
    std::optional<SignalOnStderr> signal_on = std::nullopt) {
  ProcessResult r;
  int out_pipe[2], err_pipe[2];
  if (pipe2(out_pipe, O_CLOEXEC) != 0) return r;
  if (pipe2(err_pipe, O_CLOEXEC) != 0) {
    close(out_pipe[0]);
    close(out_pipe[1]);
    return r;
  }
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_addopen(&fa, 0, "/dev/null", O_RDONLY, 0);
  posix_spawn_file_actions_adddup2(&fa, out_pipe[1], 1);
  posix_spawn_file_actions_adddup2(&fa, err_pipe[1], 2);
  std::vector<std::string> envs = internal::MakeEnv(env);
  std::vector<char*> cargv = internal::CStrings(argv);
  std::vector<char*> cenv = internal::CStrings(envs);
  pid_t pid = -1;
  const int rc =
      posix_spawn(&pid, cargv[0], &fa, nullptr, cargv.data(), cenv.data());
  posix_spawn_file_actions_destroy(&fa);
  close(out_pipe[1]);
  close(err_pipe[1]);
  if (rc != 0) {
    close(out_pipe[0]);
    close(err_pipe[0]);
    r.err = std::string("posix_spawn: ") + std::strerror(rc);
    return r;
  }
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  pollfd fds[2] = {{out_pipe[0], POLLIN, 0}, {err_pipe[0], POLLIN, 0}};
  std::string* sinks[2] = {&r.out, &r.err};
  int open_fds = 2;
  bool killed = false;
  while (open_fds > 0) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
        deadline - std::chrono::steady_clock::now());
    if (left.count() <= 0) {
      kill(pid, SIGKILL);
      killed = true;
      break;
    }
    if (poll(fds, 2, static_cast<int>(left.count())) < 0) {
      if (errno == EINTR) continue;
      break;
    }
    for (int i = 0; i < 2; ++i) {
      if (fds[i].fd < 0 || fds[i].revents == 0) continue;
      char buf[4096];
      const ssize_t n = read(fds[i].fd, buf, sizeof(buf));
      if (n > 0) {
        sinks[i]->append(buf, static_cast<size_t>(n));
        if (i == 1 && signal_on &&
            r.err.find(signal_on->needle) != std::string::npos) {
          kill(pid, signal_on->signal);
          signal_on.reset();
        }
      } else if (n == 0 || errno != EINTR) {
        close(fds[i].fd);
        fds[i].fd = -1;
        --open_fds;
      }
    }
  }
  for (pollfd& p : fds) {
    if (p.fd >= 0) close(p.fd);
  }
  int status = 0;
  while (waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  r.exit_code = ExitCodeOf(status);
  if (killed) r.err += "\n[RunProcess: killed after timeout]";
  return r;
}

// $MUGSHOTD overrides the build tree's binary (e.g. an installed one).
inline std::filesystem::path MugshotdPath() {
  if (const char* env = std::getenv("MUGSHOTD"); env && *env) return env;
  return std::filesystem::path(MUGSHOT_BINARY_DIR) / "server" / "mugshotd";
}

// A mugshotd child process on 127.0.0.1:<ephemeral port>. Its stderr (the
// log) goes to a file beside the database, readable with log(); its stdout
// is drained on a thread after the "listening" line.
class ServerProcess {
 public:
  ServerProcess() = default;
  ~ServerProcess() {
    if (pid_ > 0) (void)Stop(SIGKILL);
  }
  ServerProcess(const ServerProcess&) = delete;
  ServerProcess& operator=(const ServerProcess&) = delete;

  // Starts mugshotd --listen 127.0.0.1:0 --db <db> [extra...] and waits
  // (up to `timeout`) for "mugshotd listening on HOST:PORT". False if the
  // process exits ("mugshotd exited with status N before listening") or
  // stays silent; log() then says which, followed by its stderr.
  bool Start(const std::filesystem::path& db,
             const std::vector<std::string>& extra = {},
             std::chrono::seconds timeout = std::chrono::seconds(120)) {
    if (pid_ > 0) return false;
    log_path_ = db.string() + ".mugshotd.log";
    std::vector<std::string> argv = {MugshotdPath().string(), "--listen",
                                     "127.0.0.1:0", "--db", db.string()};
    argv.insert(argv.end(), extra.begin(), extra.end());
    int out_pipe[2];
    if (pipe2(out_pipe, O_CLOEXEC) != 0) return false;
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_addopen(&fa, 0, "/dev/null", O_RDONLY, 0);
    posix_spawn_file_actions_adddup2(&fa, out_pipe[1], 1);
    posix_spawn_file_actions_addopen(&fa, 2, log_path_.c_str(),
                                     O_WRONLY | O_CREAT | O_APPEND, 0644);
    std::vector<std::string> envs = internal::MakeEnv({});
    std::vector<char*> cargv = internal::CStrings(argv);
    std::vector<char*> cenv = internal::CStrings(envs);
    const int rc =
        posix_spawn(&pid_, cargv[0], &fa, nullptr, cargv.data(), cenv.data());
    posix_spawn_file_actions_destroy(&fa);
    close(out_pipe[1]);
    if (rc != 0) {
      close(out_pipe[0]);
      pid_ = -1;
      startup_error_ = std::string("posix_spawn ") + cargv[0] + ": " +
                       std::strerror(rc);
      return false;
    }
    out_fd_ = out_pipe[0];
    std::string line;
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    while (true) {
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
          deadline - std::chrono::steady_clock::now());
      if (left.count() <= 0) {
        startup_error_ = "no 'listening' line within the timeout";
        (void)Stop(SIGKILL);
        return false;
      }
      pollfd p{out_fd_, POLLIN, 0};
      if (poll(&p, 1, static_cast<int>(left.count())) <= 0) continue;
      char c;
      const ssize_t n = read(out_fd_, &c, 1);
      if (n <= 0) {
        // Its stdout closed: it is exiting. Its status says why (a refused
        // database, a bad flag).
        const int code = AwaitExit(deadline);
        startup_error_ = "mugshotd exited with status " + std::to_string(code) +
                         " before listening";
        return false;
      }
      if (c != '\n') {
        line.push_back(c);
        continue;
      }
      static constexpr char kPrefix[] = "mugshotd listening on ";
      if (line.rfind(kPrefix, 0) == 0) {
        address_ = line.substr(sizeof(kPrefix) - 1);
        const size_t colon = address_.rfind(':');
        port_ = colon == std::string::npos
                    ? 0
                    : std::atoi(address_.c_str() + colon + 1);
        break;
      }
      line.clear();
    }
    // Keep draining stdout so the server never blocks on a full pipe.
    drain_ = std::thread([fd = out_fd_] {
      char buf[1024];
      while (read(fd, buf, sizeof(buf)) > 0) {
      }
    });
    return port_ > 0;
  }

  // Sends `sig` (SIGTERM: graceful shutdown) and waits: the exit code (0 =
  // clean shutdown), 128 + signal, or -1 when nothing was running.
  int Stop(int sig = SIGTERM) {
    if (pid_ <= 0) return -1;
    kill(pid_, sig);
    int status = 0;
    while (waitpid(pid_, &status, 0) < 0 && errno == EINTR) {
    }
    return Reaped(status);
  }

  // SIGKILL, for crash-recovery tests.
  void Kill() { (void)Stop(SIGKILL); }

  bool running() const { return pid_ > 0; }
  pid_t pid() const { return pid_; }
  int port() const { return port_; }
  // "127.0.0.1:PORT", as printed by the server.
  const std::string& address() const { return address_; }
  // Why Start failed plus the server's log so far.
  std::string log() const {
    std::string s = startup_error_;
    if (std::FILE* f = std::fopen(log_path_.c_str(), "r")) {
      char buf[4096];
      size_t n;
      s += "\n--- mugshotd log (" + log_path_ + ") ---\n";
      while ((n = std::fread(buf, 1, sizeof(buf), f)) > 0) s.append(buf, n);
      std::fclose(f);
    }
    return s;
  }

 private:
  // After waitpid returned the child's `status`: forgets the child, closes
  // its stdout, and returns its exit code.
  int Reaped(int status) {
    pid_ = -1;
    if (drain_.joinable()) drain_.join();  // EOF once the process is gone
    if (out_fd_ >= 0) close(out_fd_);
    out_fd_ = -1;
    return ExitCodeOf(status);
  }

  // The exit code of a child that is exiting on its own; still running at
  // `deadline`, it is killed (128 + SIGKILL).
  int AwaitExit(std::chrono::steady_clock::time_point deadline) {
    while (std::chrono::steady_clock::now() < deadline) {
      int status = 0;
      const pid_t r = waitpid(pid_, &status, WNOHANG);
      if (r == pid_) return Reaped(status);
      if (r < 0 && errno != EINTR) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return Stop(SIGKILL);
  }

  pid_t pid_ = -1;
  int out_fd_ = -1;
  int port_ = 0;
  std::string address_;
  std::string log_path_;
  std::string startup_error_;
  std::thread drain_;
};

}  // namespace mugshot::testing
