// The real wentwrongd: --help, then started on free ports with
// --ready-file, streamed to, reloaded with SIGHUP, stopped with SIGTERM.
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_format.h"
#include "gmock/gmock.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "tests/service/server_test_util.h"
#include "tests/service/test_models.h"

// Last: the <resolv.h> it includes defines _res, which Eigen uses.
#include <httplib.h>

namespace wentwrong::testing {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

std::string ReadFile(const fs::path& path) {
  std::ifstream in(path);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

// The flags named at the start of a line, "  --flag ..." (--help) or
// "| `--flag` |" (a table of docs/service.md).
std::set<std::string> FlagsIn(const std::string& text, const std::string& lead,
                              char end) {
  std::set<std::string> flags;
  std::istringstream lines(text);
  for (std::string line; std::getline(lines, line);) {
    if (line.rfind(lead, 0) != 0) continue;
    const size_t stop = line.find(end, lead.size());
    flags.insert(line.substr(lead.size() - 2, stop - lead.size() + 2));
  }
  return flags;
}

// Every flag wentwrongd takes is in the flags table of docs/service.md,
// and every flag of the table is one wentwrongd takes.
TEST(WentwrongdTest, HelpListsEveryFlagTheDocsGive) {
  FILE* pipe = popen((ProgramPath("wentwrongd") + " --help").c_str(), "r");
  ASSERT_NE(pipe, nullptr);
  std::string output;
  char buffer[512];
  while (fgets(buffer, sizeof buffer, pipe) != nullptr) output += buffer;
  EXPECT_EQ(pclose(pipe), 0);
  const char* source = std::getenv("WENTWRONG_SOURCE_DIR");
  const fs::path docs =
      fs::path(source != nullptr ? source : "../..") / "docs" / "service.md";
  const std::set<std::string> documented =
      FlagsIn(ReadFile(docs), "| `--", '`');
  const std::set<std::string> taken = FlagsIn(output, "  --", ' ');
  EXPECT_GE(taken.size(), 20u) << output;
  EXPECT_EQ(taken, documented) << "wentwrongd --help against " << docs;
  EXPECT_THAT(output, HasSubstr("50051"));
}

class Daemon {
 public:
  explicit Daemon(const fs::path& ready_file) {
    const std::vector<std::string> args = {
        ProgramPath("wentwrongd"),
        "--models=" + TestModelRoot().string(),
        "--grpc-address=127.0.0.1:0",
        "--http-address=127.0.0.1:0",
        "--ready-file=" + ready_file.string(),
        "--threads=2"};
    pid_ = fork();
    if (pid_ == 0) {
      std::vector<char*> argv;
      for (const std::string& arg : args) {
        argv.push_back(const_cast<char*>(arg.c_str()));
      }
      argv.push_back(nullptr);
      execv(argv[0], argv.data());
      _exit(127);
    }
  }
  ~Daemon() {
    if (pid_ > 0) {
      kill(pid_, SIGKILL);
      waitpid(pid_, nullptr, 0);
    }
  }
  // Sends `signal_number` and returns the exit status (-1: not exited).
  int Stop(int signal_number) {
    kill(pid_, signal_number);
    int status = 0;
    const pid_t waited = waitpid(pid_, &status, 0);
    pid_ = -1;
    if (waited < 0 || !WIFEXITED(status)) return -1;
    return WEXITSTATUS(status);
  }
  pid_t pid() const { return pid_; }

 private:
  pid_t pid_ = -1;
};

TEST(WentwrongdTest, ServesThenDrainsOnSigterm) {
  const fs::path ready_file =
      fs::temp_directory_path() /
      absl::StrFormat("wentwrongd-test-%d.json", getpid());
  fs::remove(ready_file);
  Daemon daemon(ready_file);
  ASSERT_GT(daemon.pid(), 0);
  for (int i = 0; i < 3000 && !fs::exists(ready_file); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ASSERT_TRUE(fs::exists(ready_file)) << "wentwrongd did not get ready";
  int grpc_port = 0, http_port = 0, pid = 0;
  ASSERT_EQ(std::sscanf(ReadFile(ready_file).c_str(),
                        "{\"grpc_port\":%d,\"http_port\":%d,\"pid\":%d}",
                        &grpc_port, &http_port, &pid),
            3);
  EXPECT_EQ(pid, daemon.pid());
  ASSERT_GT(grpc_port, 0);
  ASSERT_GT(http_port, 0);

  auto stub = v1::AnomalyService::NewStub(
      grpc::CreateChannel(absl::StrFormat("127.0.0.1:%d", grpc_port),
                          grpc::InsecureChannelCredentials()));
  const Episode& episode = SampleEpisodes().episodes.at(0);
  StreamResult result = RunStream(*stub, EpisodeStream(episode));
  ASSERT_TRUE(result.status.ok()) << result.status.error_message();
  EXPECT_EQ(result.responses.back().identification().steps(),
            episode.steps.size());

  httplib::Client http("127.0.0.1", http_port);
  httplib::Result ready = http.Get("/readyz");
  ASSERT_TRUE(ready);
  EXPECT_EQ(ready->status, 200);

  // SIGHUP reloads (the same version: counted as a reload that went well).
  kill(daemon.pid(), SIGHUP);
  bool reloaded = false;
  for (int i = 0; i < 500 && !reloaded; ++i) {
    httplib::Result metrics = http.Get("/metrics");
    reloaded = metrics && metrics->body.find(
                              "wentwrong_model_reloads_total{result=\"ok\"} "
                              "2") != std::string::npos;
    if (!reloaded) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  EXPECT_TRUE(reloaded);

  EXPECT_EQ(daemon.Stop(SIGTERM), 0);
  EXPECT_FALSE(fs::exists(ready_file));
}

}  // namespace
}  // namespace wentwrong::testing
