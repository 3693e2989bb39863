// Runs the real mugshotd binary for an integration test: fork + exec with
// stdout on a pipe, waits for the "mugshotd listening on HOST:PORT" line and
// stops it with SIGTERM. Owns the child process; not thread-safe.
#pragma once

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <vector>

namespace mugshot::testing {

inline std::string MugshotdPath() {
  if (const char* env = std::getenv("MUGSHOTD")) return env;
  return std::string(MUGSHOT_BINARY_DIR) + "/server/mugshotd";
}

class ServerProcess {
 public:
  ServerProcess() = default;
  ServerProcess(const ServerProcess&) = delete;
  ServerProcess& operator=(const ServerProcess&) = delete;
  ~ServerProcess() {
    if (pid_ > 0) {
      kill(pid_, SIGKILL);
      waitpid(pid_, nullptr, 0);
    }
    if (out_fd_ >= 0) close(out_fd_);
  }

  // Starts `mugshotd --listen 127.0.0.1:0 --db db_path extra...`. Returns
  // false (with *error set) when it exits or prints no port within 120 s.
  bool Start(const std::string& db_path, const std::vector<std::string>& extra,
             std::string* error) {
    std::vector<std::string> args = {MugshotdPath(), "--listen",
                                     "127.0.0.1:0", "--db", db_path};
    args.insert(args.end(), extra.begin(), extra.end());
    int fds[2];
    if (pipe(fds) != 0) {
      *error = "pipe failed";
      return false;
    }
    pid_ = fork();
    if (pid_ == 0) {
      dup2(fds[1], STDOUT_FILENO);
      close(fds[0]);
      close(fds[1]);
      std::vector<char*> argv;
      for (auto& a : args) argv.push_back(a.data());
      argv.push_back(nullptr);
      execv(argv[0], argv.data());
      _exit(127);
    }
    close(fds[1]);
    out_fd_ = fds[0];
    if (pid_ < 0) {
      *error = "fork failed";
      return false;
    }
    const std::string prefix = "mugshotd listening on ";
    std::string buffer;
    bool eof = false;
    const auto until =
        std::chrono::steady_clock::now() + std::chrono::seconds(120);
    while (std::chrono::steady_clock::now() < until) {
      pollfd p{out_fd_, POLLIN, 0};
      if (poll(&p, 1, 200) > 0) {
        char chunk[256];
        const ssize_t n = read(out_fd_, chunk, sizeof chunk);
        if (n <= 0) {  // EOF: the server exited
          eof = true;
          break;
        }
        buffer.append(chunk, static_cast<size_t>(n));
        const auto at = buffer.find(prefix);
        const auto eol = at == std::string::npos ? at : buffer.find('\n', at);
        if (eol != std::string::npos) {
          address_ = buffer.substr(at + prefix.size(),
                                   eol - at - prefix.size());
          port_ = std::stoi(address_.substr(address_.rfind(':') + 1));
          return port_ > 0;
        }
      }
    }
    *error = "mugshotd printed no port line; stdout was: '" + buffer + "'";
    int status = 0;
    if (waitpid(pid_, &status, eof ? 0 : WNOHANG) == pid_) {
      pid_ = -1;
      *error += " (it exited with status " + std::to_string(status) + ")";
    }
    return false;
  }

  // SIGTERM, then waits; returns the exit code (128 + signal if killed).
  int Stop() {
    if (pid_ <= 0) return -1;
    kill(pid_, SIGTERM);
    int status = 0;
    waitpid(pid_, &status, 0);
    pid_ = -1;
    if (WIFEXITED(status)) return WEXITSTATUS(status);
    if (WIFSIGNALED(status)) return 128 + WTERMSIG(status);
    return -1;
  }

  const std::string& address() const { return address_; }
  int port() const { return port_; }
  pid_t pid() const { return pid_; }

 private:
  pid_t pid_ = -1;
  int out_fd_ = -1;
  std::string address_;
  int port_ = 0;
};

}  // namespace mugshot::testing
