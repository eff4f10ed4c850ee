// A wentwrongd process for end-to-end tests: started on free ports with
// --ready-file, stopped with SIGTERM.
#pragma once

#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <regex>
#include <string>
#include <thread>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"
#include "tests/clients/cli/command_runner.h"

extern char** environ;

namespace wentwrong::client::testing {

class ServerProcess {
 public:
  ServerProcess() = default;
  ServerProcess(const ServerProcess&) = delete;
  ServerProcess& operator=(const ServerProcess&) = delete;
  ~ServerProcess() { (void)Stop(); }

  // Starts bin/wentwrongd on `models` with its log in `scratch`, and waits
  // (up to `timeout`) for its ready file. Error naming what failed.
  absl::Status Start(const std::filesystem::path& models,
                     const std::filesystem::path& scratch,
                     std::chrono::seconds timeout = std::chrono::seconds(60)) {
    ready_ = scratch / "ready.json";
    log_ = scratch / "wentwrongd.log";
    std::filesystem::remove(ready_);
    const std::string bin = (cli::testing::BinDir() / "wentwrongd").string();
    std::vector<std::string> args = {bin,
                                     "--models",
                                     models.string(),
                                     "--grpc-address",
                                     "127.0.0.1:0",
                                     "--http-address",
                                     "127.0.0.1:0",
                                     "--ready-file",
                                     ready_.string(),
                                     "--state-dir",
                                     (scratch / "state").string()};
    std::vector<char*> argv;
    for (std::string& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    posix_spawn_file_actions_addopen(&actions, 1, log_.c_str(),
                                     O_WRONLY | O_CREAT | O_TRUNC, 0644);
    posix_spawn_file_actions_adddup2(&actions, 1, 2);
    const int rc = posix_spawn(&pid_, bin.c_str(), &actions, nullptr,
                               argv.data(), environ);
    posix_spawn_file_actions_destroy(&actions);
    if (rc != 0) {
      pid_ = 0;
      return absl::InternalError(absl::StrCat("cannot start ", bin));
    }
    return WaitReady(timeout);
  }

  // SIGTERM, then the exit status (-1 when it died of a signal).
  int Stop() {
    if (pid_ <= 0) return exit_code_;
    ::kill(pid_, SIGTERM);
    int status = 0;
    ::waitpid(pid_, &status, 0);
    pid_ = 0;
    exit_code_ = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    return exit_code_;
  }

  int grpc_port() const { return grpc_port_; }
  pid_t pid() const { return pid_; }
  std::string address() const { return absl::StrCat("127.0.0.1:", grpc_port_); }
  std::string log() const { return cli::testing::Slurp(log_); }

 private:
  absl::Status WaitReady(std::chrono::seconds timeout) {
    const auto until = std::chrono::steady_clock::now() + timeout;
    const std::regex port("\"grpc_port\"\\s*:\\s*([0-9]+)");
    while (std::chrono::steady_clock::now() < until) {
      const std::string text = cli::testing::Slurp(ready_);
      std::smatch m;
      if (text.find("http_port") != std::string::npos &&
          std::regex_search(text, m, port)) {
        grpc_port_ = std::stoi(m[1]);
        return absl::OkStatus();
      }
      int status = 0;
      if (::waitpid(pid_, &status, WNOHANG) == pid_) {
        pid_ = 0;
        return absl::InternalError(
            absl::StrCat("wentwrongd exited before it was ready: ", log()));
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return absl::DeadlineExceededError(
        absl::StrCat("wentwrongd not ready in time: ", log()));
  }

  pid_t pid_ = 0;
  int exit_code_ = -1;
  int grpc_port_ = 0;
  std::filesystem::path ready_, log_;
};

}  // namespace wentwrong::client::testing
