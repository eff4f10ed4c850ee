// `wentwrong eval`'s end-to-end verdict is what a real wentwrongd answers:
// the split's trained models (--keep-models) are served, the data set is
// replayed to the daemon, and every test episode's answer at End and at the
// first detection equals the one in results.json.
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <map>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "nlohmann/json.hpp"
#include "tests/clients/cli/command_runner.h"

namespace wentwrong::cli {
namespace {

namespace fs = std::filesystem;
using testing::RunWentwrong;

// A running wentwrongd, stopped with SIGTERM when destroyed.
class Daemon {
 public:
  Daemon(const fs::path& models, const std::string& model_set,
         const fs::path& scratch, const std::vector<std::string>& extra) {
    const fs::path ready = scratch / "ready.json";
    std::vector<std::string> args = {
        (testing::BinDir() / "wentwrongd").string(),
        "--models=" + models.string(),
        "--model-set=" + model_set,
        "--grpc-address=127.0.0.1:0",
        "--http-address=",
        "--ready-file=" + ready.string()};
    args.insert(args.end(), extra.begin(), extra.end());
    pid_ = fork();
    if (pid_ == 0) {
      std::vector<char*> argv;
      for (std::string& a : args) argv.push_back(a.data());
      argv.push_back(nullptr);
      execv(argv[0], argv.data());
      _exit(127);
    }
    for (int i = 0; i < 3000 && !fs::exists(ready); ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    if (fs::exists(ready)) {
      const nlohmann::json j = nlohmann::json::parse(testing::Slurp(ready));
      port_ = j["grpc_port"];
    }
  }
  ~Daemon() {
    if (pid_ <= 0) return;
    kill(pid_, SIGTERM);
    int status = 0;
    waitpid(pid_, &status, 0);
  }
  int port() const { return port_; }

 private:
  pid_t pid_ = -1;
  int port_ = 0;
};

struct Answers {
  std::string at_end;
  std::string at_detection;  // empty: no identification at detection
};

// The replay's answers per episode from --answers-out.
std::map<std::string, Answers> ReadAnswers(const fs::path& file) {
  std::map<std::string, Answers> out;
  std::ifstream in(file);
  std::string line;
  while (std::getline(in, line)) {
    const nlohmann::json j = nlohmann::json::parse(line);
    if (j["kind"] != "identification") continue;
    Answers& a = out[j["episode"]];
    (j["trigger"] == "end" ? a.at_end : a.at_detection) = j["cause"];
  }
  return out;
}

void ExpectSameAnswers(const fs::path& data, const fs::path& scratch,
                       const std::string& engines,
                       const std::vector<std::string>& verdict_flags) {
  const fs::path report = scratch / "report";
  const fs::path models = scratch / "models";
  testing::CommandResult r = RunWentwrong(
      absl::StrCat("eval --data '", data.string(), "' --out '", report.string(),
                   "' --engines ", engines,
                   " --splits 1 --quiet --keep-models '", models.string(), "' ",
                   absl::StrJoin(verdict_flags, " ")),
      scratch);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const nlohmann::json results =
      nlohmann::json::parse(testing::Slurp(report / "results.json"));
  const nlohmann::json& verdict = results["verdict"];
  ASSERT_TRUE(verdict["episodes"].is_array());
  ASSERT_FALSE(verdict["episodes"].empty());

  Daemon daemon(models, "eval-split-1", scratch, verdict_flags);
  ASSERT_GT(daemon.port(), 0) << "wentwrongd did not get ready";
  const fs::path answers_file = scratch / "answers.jsonl";
  r = RunWentwrong(absl::StrCat("replay --server 127.0.0.1:", daemon.port(),
                                " --answers-out '", answers_file.string(),
                                "' '", data.string(), "'"),
                   scratch);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const std::map<std::string, Answers> answers = ReadAnswers(answers_file);
  int anomalous = 0, detected = 0;
  for (const nlohmann::json& e : verdict["episodes"]) {
    const std::string id = e["id"];
    ASSERT_TRUE(answers.count(id)) << id << " was not answered";
    const Answers& a = answers.at(id);
    EXPECT_EQ(a.at_end, e["answer"]) << id;
    const std::string at_detection =
        e.contains("answer_at_detection") ? e["answer_at_detection"] : "";
    EXPECT_EQ(a.at_detection, at_detection) << id;
    anomalous += e["gold"] != results["classes"][0];
    detected += e.contains("detection_step");
  }
  // The comparison covers anomalous episodes and detections.
  EXPECT_GT(anomalous, 0);
  EXPECT_GT(detected, 0);
  EXPECT_EQ(verdict["at_end"]["episodes"], verdict["episodes"].size());
}

class EvalVerdictTest : public ::testing::Test {
 protected:
  void SetUp() override { scratch_ = testing::ScratchDir(); }
  void TearDown() override { fs::remove_all(scratch_); }
  fs::path scratch_;
};

TEST_F(EvalVerdictTest, EqualsWhatWentwrongdAnswersOnReplay) {
  ExpectSameAnswers(testing::SampleData(scratch_), scratch_, "hmm,crf-arow",
                    {"--require-detection=true", "--engines-detect=false"});
}

TEST_F(EvalVerdictTest, EqualsWentwrongdWithoutTheGateToo) {
  ExpectSameAnswers(testing::SampleData(scratch_), scratch_, "hmm,crf-arow",
                    {"--require-detection=false"});
}

TEST_F(EvalVerdictTest, EqualsWentwrongdWhenTheEnginesMayDetect) {
  ExpectSameAnswers(testing::SampleData(scratch_), scratch_, "hmm,crf-arow",
                    {"--require-detection=true", "--engines-detect=true",
                     "--unknown-confidence=0.4"});
}

}  // namespace
}  // namespace wentwrong::cli
