// Helpers of the ROS bridge's end-to-end tests: child processes (rosmaster,
// the bridge, rosbag play, the topic recorder), a ROS master of the test's
// own on a free loopback port with ROS_HOME in a scratch folder, and the
// simulated data set and bag the tests share.
#pragma once

#include <sys/types.h>

#include <chrono>
#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace wentwrong::ros_bridge::testing {

// A child process with its stdout and stderr in a log file.
class Child {
 public:
  Child() = default;
  Child(const Child&) = delete;
  Child& operator=(const Child&) = delete;
  ~Child() { Stop(); }

  // Starts argv[0] (a path, or a name looked up on PATH) with `env` added
  // to this process's environment.
  absl::Status Start(const std::vector<std::string>& argv,
                     const std::vector<std::string>& env,
                     const std::filesystem::path& log);
  // SIGINT, then SIGKILL after `grace`; the exit code (-1: a signal).
  int Stop(std::chrono::milliseconds grace = std::chrono::seconds(5));
  void Kill();  // SIGKILL, at once
  // Waits up to `timeout` for it to exit; its exit code, or nullopt.
  std::optional<int> Wait(std::chrono::milliseconds timeout);
  bool running() const { return pid_ > 0; }
  std::string log() const;

 private:
  pid_t pid_ = 0;
  int exit_code_ = -1;
  std::filesystem::path log_;
};

// Runs a command to its end (at most `timeout`); its exit code and output.
struct RunResult {
  int exit_code = -1;
  std::string output;
};
RunResult Run(const std::vector<std::string>& argv,
              const std::vector<std::string>& env,
              const std::filesystem::path& scratch,
              std::chrono::seconds timeout = std::chrono::seconds(120));

// A rosmaster of the test's own: a free loopback port, ROS_HOME and the
// logs under `scratch`, /use_sim_time set.
class RosMaster {
 public:
  absl::Status Start(const std::filesystem::path& scratch);
  void Stop() { master_.Stop(); }
  // ROS_MASTER_URI, ROS_HOME, ROS_LOG_DIR and ROS_IP for child processes.
  const std::vector<std::string>& env() const { return env_; }

 private:
  Child master_;
  std::vector<std::string> env_;
};

// A free TCP port on 127.0.0.1 (bound, then released).
int FreePort();

// Polls `done` every 50 ms until it is true or `timeout` passes.
bool WaitFor(const std::function<bool()>& done,
             std::chrono::milliseconds timeout);

// The lines of a file written by ros_topic_lines: (topic, data).
std::vector<std::pair<std::string, std::string>> TopicLines(
    const std::filesystem::path& file);

}  // namespace wentwrong::ros_bridge::testing
