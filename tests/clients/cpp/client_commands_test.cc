// `wentwrong replay` and `wentwrong load` end to end, against a wentwrongd
// process serving the shared test model set.
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/clients/cli/command_runner.h"
#include "tests/clients/cpp/server_process.h"
#include "tests/service/test_models.h"

namespace wentwrong::client {
namespace {

namespace fs = std::filesystem;
using cli::testing::CommandResult;
using cli::testing::RunWentwrong;
using ::testing::HasSubstr;
using ::testing::Not;

class ClientCommandsTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    scratch_ = new fs::path(fs::temp_directory_path() /
                            absl::StrCat("ww_client_commands_", ::getpid()));
    fs::create_directories(*scratch_);
    server_ = new testing::ServerProcess();
    const absl::Status started =
        server_->Start(wentwrong::testing::TestModelRoot(), *scratch_);
    ASSERT_TRUE(started.ok()) << started;
  }
  static void TearDownTestSuite() {
    delete server_;
    fs::remove_all(*scratch_);
    delete scratch_;
  }
  void SetUp() override { ASSERT_GT(server_->grpc_port(), 0); }

  static std::string Sample() {
    return (cli::testing::SourceDir() / "data" / "sample").string();
  }
  static CommandResult Run(const std::string& args) {
    return RunWentwrong(args, *scratch_);
  }

  static fs::path* scratch_;
  static testing::ServerProcess* server_;
};
fs::path* ClientCommandsTest::scratch_ = nullptr;
testing::ServerProcess* ClientCommandsTest::server_ = nullptr;

TEST_F(ClientCommandsTest, ReplayPrintsEveryEpisodeAndASummary) {
  const CommandResult r =
      Run(absl::StrCat("replay --server ", server_->address(), " '", Sample(),
                       "' --parallel 3"));
  ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
  for (const Episode& e : wentwrong::testing::SampleEpisodes().episodes) {
    EXPECT_THAT(r.out, HasSubstr(absl::StrCat(e.info.id(), " (")))
        << e.info.id();
    EXPECT_THAT(r.out, HasSubstr("truth " + e.info.cause()));
  }
  for (const char* engine : {"lstm", "hmm", "crf-lbfgs", "crf-arow"}) {
    EXPECT_THAT(r.out, HasSubstr(absl::StrCat("  ", engine, " ")));
  }
  EXPECT_THAT(r.out, HasSubstr("consensus"));
  EXPECT_THAT(r.out, HasSubstr("detection"));
  EXPECT_THAT(r.out, HasSubstr("== summary: 9 episodes streamed, 0 failed"));
  EXPECT_THAT(r.out, HasSubstr("cause accuracy"));
}

TEST_F(ClientCommandsTest, ReplayOfOneEpisodeFileWithChosenEngines) {
  const CommandResult r = Run(absl::StrCat(
      "replay --server ", server_->address(), " --engines lstm,hmm '", Sample(),
      "/episodes/ep004-dis-pick.jsonl' --plan-events"));
  ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
  EXPECT_THAT(r.out, HasSubstr("ep004-dis-pick (pick"));
  EXPECT_THAT(r.out, HasSubstr("truth DIS at "));
  EXPECT_THAT(r.out, Not(HasSubstr("crf-arow")));
  EXPECT_THAT(r.out, HasSubstr("1 episodes streamed, 0 failed"));
}

TEST_F(ClientCommandsTest, ReplayUsageAndFailures) {
  EXPECT_EQ(Run("replay --server 127.0.0.1:1").exit_code, 2);
  EXPECT_EQ(Run("replay '" + Sample() + "'").exit_code, 2);
  EXPECT_EQ(Run("replay --server x --parallel 0 '" + Sample() + "'").exit_code,
            2);
  const CommandResult missing =
      Run(absl::StrCat("replay --server ", server_->address(), " '", Sample(),
                       "/episodes/nope.jsonl'"));
  EXPECT_EQ(missing.exit_code, 1);
  EXPECT_THAT(missing.err, HasSubstr("nope"));
  const CommandResult unknown = Run(
      absl::StrCat("replay --server ", server_->address(), " --engines nope '",
                   Sample(), "/episodes/ep001-safe-pick.jsonl'"));
  EXPECT_EQ(unknown.exit_code, 1);
  EXPECT_THAT(unknown.out, HasSubstr("stream failed"));
  const CommandResult unreachable = Run(absl::StrCat(
      "replay --server 127.0.0.1:1 --connect-timeout 0.2 '", Sample(), "'"));
  EXPECT_EQ(unreachable.exit_code, 1);
  EXPECT_THAT(unreachable.err, HasSubstr("cannot connect"));
}

TEST_F(ClientCommandsTest, ReplayGoesOnToTheNextServerAndLogsEveryAnswer) {
  // Nothing listens on port 1: the first attempt fails, the second goes to
  // the server.
  const fs::path log = *scratch_ / "answers.jsonl";
  const CommandResult r = Run(absl::StrCat(
      "replay --server 127.0.0.1:1,", server_->address(),
      " --connect-timeout 2 --initial-backoff 0.01 --answers-out '",
      log.string(), "' '", Sample(), "/episodes/ep004-dis-pick.jsonl'"));
  ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
  EXPECT_THAT(r.out, HasSubstr("stream 1 to 127.0.0.1:1 broke after 0 "
                               "answers"));
  EXPECT_THAT(r.out, HasSubstr("consensus"));
  std::ifstream in(log);
  std::string line;
  std::vector<std::string> lines;
  while (std::getline(in, line)) lines.push_back(line);
  const Episode* episode = nullptr;
  for (const Episode& e : wentwrong::testing::SampleEpisodes().episodes) {
    if (e.info.id() == "ep004-dis-pick") episode = &e;
  }
  ASSERT_NE(episode, nullptr);
  // SessionInfo, every step once in order, the detection's and the final
  // identification.
  ASSERT_EQ(lines.size(), 1 + episode->steps.size() + 2) << r.out;
  EXPECT_THAT(lines.front(),
              HasSubstr("{\"episode\":\"ep004-dis-pick\",\"seq\":1,"
                        "\"kind\":\"session\""));
  for (size_t i = 0; i < episode->steps.size(); ++i) {
    EXPECT_THAT(lines,
                ::testing::Contains(HasSubstr(absl::StrCat(
                    "\"kind\":\"step\",\"step\":", i, ",\"attempt\":2}"))))
        << i;
  }
  EXPECT_THAT(lines.back(),
              HasSubstr("\"kind\":\"identification\",\"trigger\":\"end\","
                        "\"cause\":\"DIS\""));
  for (const std::string& l : lines)
    EXPECT_THAT(l, HasSubstr("\"attempt\":2}"));
}

TEST_F(ClientCommandsTest, ReplayRetryFlagsAreChecked) {
  const std::string episode = Sample() + "/episodes/ep004-dis-pick.jsonl'";
  const CommandResult attempts = Run(absl::StrCat(
      "replay --server ", server_->address(), " --max-attempts 0 '", episode));
  EXPECT_EQ(attempts.exit_code, 2);
  EXPECT_THAT(attempts.err, HasSubstr("--max-attempts"));
  const CommandResult backoff =
      Run(absl::StrCat("replay --server ", server_->address(),
                       " --initial-backoff 2 --max-backoff 1 '", episode));
  EXPECT_EQ(backoff.exit_code, 2);
  EXPECT_THAT(backoff.err, HasSubstr("--max-backoff"));
  const CommandResult empty =
      Run(absl::StrCat("replay --server ", server_->address(), ", '", episode));
  EXPECT_EQ(empty.exit_code, 2);
  EXPECT_THAT(empty.err, HasSubstr("empty target"));
}

// A small data set with raw streams (simulate --raw), made once.
std::string RawSet(const fs::path& scratch) {
  static const std::string* const dir = [&] {
    const fs::path out = scratch / "rawset";
    const CommandResult r = RunWentwrong(
        absl::StrCat("simulate --out '", out.string(),
                     "' --seed 3 --episodes-dis 1 --episodes-loc 1 "
                     "--episodes-tower 1 --unb-fraction 1 --threads 2 --raw"),
        scratch);
    EXPECT_EQ(r.exit_code, 0) << r.out << r.err;
    return new std::string(out.string());
  }();
  return *dir;
}

TEST_F(ClientCommandsTest, ReplayRawStreamsTheRawFormToWentwrongd) {
  const CommandResult r =
      Run(absl::StrCat("replay --raw --server ", server_->address(), " '",
                       RawSet(*scratch_), "' --parallel 2"));
  ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
  EXPECT_THAT(r.out, HasSubstr("(raw form)"));
  EXPECT_THAT(r.out, HasSubstr("consensus"));
  EXPECT_THAT(r.out, Not(HasSubstr("refused seq")));
  EXPECT_THAT(r.out, HasSubstr("== summary: 3 episodes streamed, 0 failed"));
  // A data set without raw streams: every episode fails, naming the file.
  const CommandResult none =
      Run(absl::StrCat("replay --raw --server ", server_->address(), " '",
                       Sample(), "/episodes/ep001-safe-pick.jsonl'"));
  EXPECT_EQ(none.exit_code, 1);
  EXPECT_THAT(none.out, HasSubstr("not streamed"));
  EXPECT_THAT(none.out, HasSubstr("ep001-safe-pick.rawpb"));
}

TEST_F(ClientCommandsTest, CompareRawPrintsBothFormsAndTheAgreement) {
  const CommandResult r =
      Run(absl::StrCat("replay --compare-raw --models '",
                       wentwrong::testing::TestModelRoot().string(), "' '",
                       RawSet(*scratch_), "'"));
  ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
  EXPECT_THAT(r.out, HasSubstr("== fused and raw forms of 3 episodes"));
  EXPECT_THAT(r.out, HasSubstr("== agreement: "));
  EXPECT_THAT(r.out, HasSubstr("/3 episodes"));
  EXPECT_THAT(r.out, HasSubstr("gripper state"));
  EXPECT_EQ(Run(absl::StrCat("replay --compare-raw --server x '",
                             RawSet(*scratch_), "'"))
                .exit_code,
            2);
  const CommandResult no_models =
      Run(absl::StrCat("replay --compare-raw --models '", scratch_->string(),
                       "/none' '", RawSet(*scratch_), "'"));
  EXPECT_EQ(no_models.exit_code, 1);
}

TEST_F(ClientCommandsTest, LoadReportsObservationsAndNoErrors) {
  const CommandResult r =
      Run(absl::StrCat("load --server ", server_->address(),
                       " --robots 5 --rate 10 "
                       "--duration 2 --data '",
                       Sample(), "' --server-pid ", server_->pid()));
  ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
  EXPECT_THAT(r.out, HasSubstr("== load: 5 robots at 10 Hz for 2 s"));
  EXPECT_THAT(r.out, HasSubstr("observations   sent "));
  EXPECT_THAT(r.out, Not(HasSubstr("answered 0:")));
  EXPECT_THAT(r.out, HasSubstr("0 refused requests, 0 failed streams"));
  EXPECT_THAT(r.out, HasSubstr("step latency   p50 "));
  EXPECT_THAT(r.out, HasSubstr("server         CPU "));
  EXPECT_THAT(r.out, HasSubstr("sessions open"));
}

TEST_F(ClientCommandsTest, LoadUsage) {
  EXPECT_EQ(Run("load --robots 5").exit_code, 2);
  EXPECT_EQ(Run("load --server x --robots 0").exit_code, 2);
  EXPECT_EQ(Run("load --server x --rate -1").exit_code, 2);
}

// Last: the server drains and exits 0 on SIGTERM.
TEST_F(ClientCommandsTest, ZzServerStopsCleanly) {
  EXPECT_EQ(server_->Stop(), 0) << server_->log();
}

}  // namespace
}  // namespace wentwrong::client
