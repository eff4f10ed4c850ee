// The real wentwrongd's security flags: bad combinations and bad files exit
// 2 naming the flag or file; with TLS, tokens and a metrics port it serves
// `wentwrong`'s channels (MakeChannel with a CA and a token).
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <thread>
#include <vector>

#include "clients/cpp/episode_client.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/service/security_test_certs.h"
#include "tests/service/server_test_util.h"
#include "tests/service/test_models.h"

namespace wentwrong::testing {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

struct Exit {
  int code = -1;
  std::string err;
};

// Runs `command` (a shell line) until it exits; its exit code and output.
Exit RunCommand(const std::string& command) {
  FILE* pipe = popen((command + " 2>&1").c_str(), "r");
  Exit exit;
  if (pipe == nullptr) return exit;
  char buffer[512];
  while (fgets(buffer, sizeof(buffer), pipe) != nullptr) exit.err += buffer;
  const int status = pclose(pipe);
  exit.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return exit;
}

// Runs wentwrongd with `args` until it exits.
Exit RunToExit(const std::vector<std::string>& args) {
  std::string command = ProgramPath("wentwrongd");
  for (const std::string& arg : args) command += " '" + arg + "'";
  return RunCommand(command +
                    " --grpc-address=127.0.0.1:0 --http-address=127.0.0.1:0");
}

class SecurityWentwrongdTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("wentwrong_security_daemon_" + std::to_string(getpid()));
    fs::remove_all(dir_);
    pki_ = WriteTestPki(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string Models() const { return "--models=" + TestModelRoot().string(); }

  fs::path dir_;
  TestPki pki_;
};

TEST_F(SecurityWentwrongdTest, BadFlagsAndFilesExit2NamingThem) {
  Exit half = RunToExit({Models(), "--tls-cert", pki_.server_cert.string()});
  EXPECT_EQ(half.code, 2);
  EXPECT_THAT(half.err, HasSubstr("--tls-cert needs --tls-key"));
  Exit ca = RunToExit({Models(), "--tls-client-ca", pki_.ca.string()});
  EXPECT_EQ(ca.code, 2);
  EXPECT_THAT(ca.err, HasSubstr("--tls-client-ca needs --tls-cert"));
  Exit mismatch = RunToExit({Models(), "--tls-cert", pki_.server_cert.string(),
                             "--tls-key", pki_.client_key.string()});
  EXPECT_EQ(mismatch.code, 2);
  EXPECT_THAT(mismatch.err, HasSubstr("--tls-key " + pki_.client_key.string() +
                                      ": is not the key of the certificate"));
  Exit missing = RunToExit({Models(), "--tls-cert", (dir_ / "no.pem").string(),
                            "--tls-key", pki_.server_key.string()});
  EXPECT_EQ(missing.code, 2);
  EXPECT_THAT(missing.err,
              HasSubstr((dir_ / "no.pem").string() + ": cannot be read"));
  WriteText(dir_ / "tokens",
            "a aaaaaaaaaaaaaaaaaaaa stream\n\nb bbbbbbbbbbbbbbbbbbbb sing\n");
  Exit tokens =
      RunToExit({Models(), "--tokens-file", (dir_ / "tokens").string()});
  EXPECT_EQ(tokens.code, 2);
  EXPECT_THAT(tokens.err,
              HasSubstr("--tokens-file: " + (dir_ / "tokens").string() +
                        ":3: unknown scope \"sing\""));
}

TEST_F(SecurityWentwrongdTest, ServesTlsTokensAndAMetricsPort) {
  WriteText(dir_ / "tokens", "robot robot-secret-0123456789 stream,read\n");
  const fs::path ready = dir_ / "ready.json";
  const std::vector<std::string> args = {
      ProgramPath("wentwrongd"),
      Models(),
      "--grpc-address=127.0.0.1:0",
      "--http-address=127.0.0.1:0",
      "--metrics-address=127.0.0.1:0",
      "--tls-cert=" + pki_.server_cert.string(),
      "--tls-key=" + pki_.server_key.string(),
      "--tokens-file=" + (dir_ / "tokens").string(),
      "--ready-file=" + ready.string()};
  const pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    std::vector<char*> argv;
    for (const std::string& arg : args) {
      argv.push_back(const_cast<char*>(arg.c_str()));
    }
    argv.push_back(nullptr);
    execv(argv[0], argv.data());
    _exit(127);
  }
  for (int i = 0; i < 3000 && !fs::exists(ready); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  int grpc_port = 0, http_port = 0, daemon_pid = 0, metrics_port = 0;
  const bool got_ready =
      fs::exists(ready) &&
      std::sscanf(ReadText(ready).c_str(),
                  "{\"grpc_port\":%d,\"http_port\":%d,\"pid\":%d,"
                  "\"metrics_port\":%d}",
                  &grpc_port, &http_port, &daemon_pid, &metrics_port) == 4;
  // In a lambda: its ASSERTs return to the SIGTERM below.
  const auto exercise = [&] {
    EXPECT_GT(metrics_port, 0);
    client::ChannelSecurity security;
    security.tls_ca = pki_.ca.string();
    security.tls_server_name = "localhost";
    security.token = "robot-secret-0123456789";
    absl::StatusOr<std::shared_ptr<grpc::Channel>> channel =
        client::MakeChannel("127.0.0.1:" + std::to_string(grpc_port), security);
    ASSERT_TRUE(channel.ok()) << channel.status();
    auto stub = v1::AnomalyService::NewStub(*channel);
    const Episode& episode = SampleEpisodes().episodes.at(0);
    absl::StatusOr<client::EpisodeAnswers> answers =
        client::StreamEpisode(*stub, EpisodeStream(episode));
    ASSERT_TRUE(answers.ok()) << answers.status();
    EXPECT_TRUE(answers->status.ok()) << answers->status.error_message();
    EXPECT_NE(answers->final_identification(), nullptr);

    // wentwrong replay with the CA and the token file, and without the
    // token.
    WriteText(dir_ / "robot.token", "robot-secret-0123456789\n");
    const char* source = std::getenv("WENTWRONG_SOURCE_DIR");
    ASSERT_NE(source, nullptr);
    const std::string replay =
        ProgramPath("wentwrong") +
        " replay --server 127.0.0.1:" + std::to_string(grpc_port) +
        " --tls-ca " + pki_.ca.string() + " --tls-server-name localhost " +
        source + "/data/sample";
    Exit with =
        RunCommand(replay + " --token-file " + (dir_ / "robot.token").string());
    EXPECT_EQ(with.code, 0) << with.err;
    EXPECT_THAT(with.err, HasSubstr("9 episodes streamed, 0 failed"));
    Exit without = RunCommand(replay);
    EXPECT_NE(without.code, 0);
    EXPECT_THAT(without.err, HasSubstr("missing bearer token"));
  };
  if (got_ready) exercise();
  kill(pid, SIGTERM);
  int status = 0;
  waitpid(pid, &status, 0);
  ASSERT_TRUE(got_ready) << "wentwrongd did not get ready";
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0);
}

}  // namespace
}  // namespace wentwrong::testing
