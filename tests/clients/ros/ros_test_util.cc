#include "tests/clients/ros/ros_test_util.h"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <signal.h>
#include <spawn.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <fstream>
#include <optional>
#include <thread>

#include "absl/strings/str_cat.h"

extern char** environ;

namespace wentwrong::ros_bridge::testing {
namespace fs = std::filesystem;

namespace {

std::string Slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), {}};
}

}  // namespace

absl::Status Child::Start(const std::vector<std::string>& argv,
                          const std::vector<std::string>& env,
                          const fs::path& log) {
  log_ = log;
  std::vector<std::string> args = argv;
  std::vector<char*> cargs;
  for (std::string& a : args) cargs.push_back(a.data());
  cargs.push_back(nullptr);
  std::vector<std::string> envs;
  for (char** e = environ; *e != nullptr; ++e) envs.push_back(*e);
  for (const std::string& e : env) envs.push_back(e);
  std::vector<char*> cenv;
  for (std::string& e : envs) cenv.push_back(e.data());
  cenv.push_back(nullptr);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 1, log.c_str(),
                                   O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_adddup2(&actions, 1, 2);
  posix_spawnattr_t attr;
  posix_spawnattr_init(&attr);
  // A process group of its own, so that Stop reaches its children too
  // (rosmaster's, rosbag's).
  posix_spawnattr_setflags(&attr, POSIX_SPAWN_SETPGROUP);
  posix_spawnattr_setpgroup(&attr, 0);
  const int rc = posix_spawnp(&pid_, args[0].c_str(), &actions, &attr,
                              cargs.data(), cenv.data());
  posix_spawn_file_actions_destroy(&actions);
  posix_spawnattr_destroy(&attr);
  if (rc != 0) {
    pid_ = 0;
    return absl::InternalError(absl::StrCat("cannot start ", args[0]));
  }
  return absl::OkStatus();
}

std::optional<int> Child::Wait(std::chrono::milliseconds timeout) {
  if (pid_ <= 0) return exit_code_;
  const auto until = std::chrono::steady_clock::now() + timeout;
  while (true) {
    int status = 0;
    if (::waitpid(pid_, &status, WNOHANG) == pid_) {
      pid_ = 0;
      exit_code_ = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
      return exit_code_;
    }
    if (std::chrono::steady_clock::now() >= until) return std::nullopt;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
}

int Child::Stop(std::chrono::milliseconds grace) {
  if (pid_ <= 0) return exit_code_;
  ::kill(-pid_, SIGINT);
  if (!Wait(grace).has_value()) {
    ::kill(-pid_, SIGKILL);
    (void)Wait(std::chrono::seconds(10));
  }
  return exit_code_;
}

void Child::Kill() {
  if (pid_ <= 0) return;
  ::kill(-pid_, SIGKILL);
  (void)Wait(std::chrono::seconds(10));
}

std::string Child::log() const { return Slurp(log_); }

RunResult Run(const std::vector<std::string>& argv,
              const std::vector<std::string>& env, const fs::path& scratch,
              std::chrono::seconds timeout) {
  static int counter = 0;
  const fs::path log = scratch / absl::StrCat("run", ++counter, ".log");
  Child child;
  RunResult result;
  if (!child.Start(argv, env, log).ok()) return result;
  std::optional<int> code = child.Wait(timeout);
  if (!code.has_value()) child.Kill();
  result.exit_code = code.value_or(-1);
  result.output = child.log();
  return result;
}

int FreePort() {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  addr.sin_port = 0;
  socklen_t len = sizeof(addr);
  int port = 0;
  if (::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) == 0 &&
      ::getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len) == 0) {
    port = ntohs(addr.sin_port);
  }
  ::close(fd);
  return port;
}

bool WaitFor(const std::function<bool()>& done,
             std::chrono::milliseconds timeout) {
  const auto until = std::chrono::steady_clock::now() + timeout;
  while (!done()) {
    if (std::chrono::steady_clock::now() >= until) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  return true;
}

absl::Status RosMaster::Start(const fs::path& scratch) {
  const int port = FreePort();
  const fs::path home = scratch / "ros_home";
  fs::create_directories(home / "log");
  env_ = {absl::StrCat("ROS_MASTER_URI=http://127.0.0.1:", port),
          absl::StrCat("ROS_HOME=", home.string()),
          absl::StrCat("ROS_LOG_DIR=", (home / "log").string()),
          "ROS_IP=127.0.0.1", "ROS_HOSTNAME=127.0.0.1"};
  absl::Status started =
      master_.Start({"rosmaster", "--core", "-p", absl::StrCat(port)}, env_,
                    scratch / "rosmaster.log");
  if (!started.ok()) return started;
  // The master answers once rosparam can set a parameter on it.
  const bool up = WaitFor(
      [&] {
        return Run({"rosparam", "set", "/use_sim_time", "true"}, env_, scratch,
                   std::chrono::seconds(10))
                   .exit_code == 0;
      },
      std::chrono::seconds(30));
  if (!up) {
    return absl::DeadlineExceededError(
        absl::StrCat("rosmaster did not answer: ", master_.log()));
  }
  return absl::OkStatus();
}

std::vector<std::pair<std::string, std::string>> TopicLines(
    const fs::path& file) {
  std::vector<std::pair<std::string, std::string>> lines;
  std::ifstream in(file);
  std::string line;
  while (std::getline(in, line)) {
    const size_t space = line.find(' ');
    if (space == std::string::npos) continue;
    lines.emplace_back(line.substr(0, space), line.substr(space + 1));
  }
  return lines;
}

}  // namespace wentwrong::ros_bridge::testing
