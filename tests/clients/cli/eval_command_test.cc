// End-to-end tests of `wentwrong eval`.
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>

#include "absl/strings/str_cat.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "nlohmann/json.hpp"
#include "tests/clients/cli/command_runner.h"

namespace wentwrong::cli {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;
using testing::RunWentwrong;

class EvalCommandTest : public ::testing::Test {
 protected:
  void SetUp() override {
    scratch_ = testing::ScratchDir();
    data_ = testing::SampleData(scratch_);
  }
  void TearDown() override { fs::remove_all(scratch_); }

  std::string Eval(const std::string& out, const std::string& flags) {
    return absl::StrCat("eval --data '", data_.string(), "' --out '",
                        (scratch_ / out).string(), "' ", flags);
  }

  fs::path scratch_, data_;
};

TEST_F(EvalCommandTest, WritesTheReportInTheDocumentedShape) {
  const testing::CommandResult r =
      RunWentwrong(Eval("report",
                        "--engines lstm,hmm --splits 2 --param epochs=3 "
                        "--param hidden=8"),
                   scratch_);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("Overall"));
  EXPECT_THAT(r.out, HasSubstr("F-score    lstm"));
  EXPECT_THAT(r.err, HasSubstr("[4/4]"));
  const nlohmann::json j =
      nlohmann::json::parse(testing::Slurp(scratch_ / "report/results.json"));
  EXPECT_TRUE(j["data"].is_string());
  EXPECT_EQ(j["splits"], 2);
  const std::vector<std::string> classes = j["classes"];
  ASSERT_GE(classes.size(), 2u);
  for (const char* engine : {"lstm", "hmm"}) {
    const nlohmann::json& e = j["engines"][engine];
    for (const std::string& c : classes) {
      EXPECT_TRUE(e["steps"][c]["f1"]["mean"].is_number()) << engine << c;
      EXPECT_TRUE(e["steps"][c]["precision"]["std"].is_number());
      EXPECT_TRUE(e["steps"][c]["recall"]["mean"].is_number());
    }
    EXPECT_TRUE(e["steps"]["overall"]["f1"]["std"].is_number());
    for (const char* kind : {"cases", "cases_all"}) {
      EXPECT_EQ(e[kind]["labels"].size(), classes.size());
      EXPECT_EQ(e[kind]["confusion"].size(), classes.size());
      EXPECT_TRUE(e[kind]["accuracy"]["mean"].is_number());
      const cv::Mat img = cv::imread(
          (scratch_ / "report" / absl::StrCat(engine, ".", kind, ".png"))
              .string());
      EXPECT_FALSE(img.empty()) << engine << kind;
    }
    EXPECT_TRUE(e["train_seconds"].is_number());
    EXPECT_FALSE(
        cv::imread(
            (scratch_ / "report" / absl::StrCat(engine, ".steps.png")).string())
            .empty());
  }
  EXPECT_THAT(testing::Slurp(scratch_ / "report/report.md"),
              HasSubstr("| F-score | hmm |"));
}

TEST_F(EvalCommandTest, SameSeedSameNumbersWhateverTheThreads) {
  const std::string flags =
      "--engines hmm,crf-arow --splits 2 --seed 9 --param epochs=2 --quiet";
  const testing::CommandResult a =
      RunWentwrong(Eval("a", absl::StrCat(flags, " --threads 1")), scratch_);
  const testing::CommandResult b =
      RunWentwrong(Eval("b", absl::StrCat(flags, " --threads 2")), scratch_);
  ASSERT_EQ(a.exit_code, 0) << a.err;
  ASSERT_EQ(b.exit_code, 0) << b.err;
  EXPECT_EQ(a.err, "");
  const nlohmann::json ja =
      nlohmann::json::parse(testing::Slurp(scratch_ / "a/results.json"));
  const nlohmann::json jb =
      nlohmann::json::parse(testing::Slurp(scratch_ / "b/results.json"));
  for (const char* engine : {"hmm", "crf-arow"}) {
    EXPECT_EQ(ja["engines"][engine]["steps"], jb["engines"][engine]["steps"]);
    EXPECT_EQ(ja["engines"][engine]["cases_all"],
              jb["engines"][engine]["cases_all"]);
  }
}

TEST_F(EvalCommandTest, BadInputsFailClearly) {
  testing::CommandResult r =
      RunWentwrong(Eval("r", "--engines hmm --train-fraction 1.5"), scratch_);
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.err, HasSubstr("train fraction 1.5"));
  r = RunWentwrong(Eval("r", "--engines lstm,nope"), scratch_);
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.err, HasSubstr("unknown engine \"nope\""));
  r = RunWentwrong(Eval("r", "--engines hmm --param nosuch=1"), scratch_);
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.err, HasSubstr("nosuch"));
  r = RunWentwrong(Eval("r", "--engines hmm --splits 0"), scratch_);
  EXPECT_EQ(r.exit_code, 2);
  r = RunWentwrong("eval --engines hmm", scratch_);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_THAT(r.err, HasSubstr("--data"));
  EXPECT_FALSE(fs::exists(scratch_ / "r"));
}

TEST_F(EvalCommandTest, TrainAndEvalRunOnAnImportedCsvDataSet) {
  // Twelve episodes of 20 steps: "drift" rises from step 8 in FAULT ones, a
  // categorical "mode" column rides along.
  std::string csv = "episode,t,drift,mode,label\n";
  for (int e = 0; e < 12; ++e) {
    const bool fault = e % 2 == 1;
    for (int t = 0; t < 20; ++t) {
      const bool on = fault && t >= 8;
      absl::StrAppend(&csv, "e", e, ",", t * 0.1, ",",
                      (on ? 2.0 : 0.0) + 0.01 * ((e * 7 + t * 3) % 5), ",",
                      t % 2 == 0 ? "a" : "b", ",", on ? "FAULT" : "SAFE", "\n");
    }
  }
  std::ofstream(scratch_ / "data.csv") << csv;
  testing::CommandResult r = RunWentwrong(
      absl::StrCat("import-csv --csv '", (scratch_ / "data.csv").string(),
                   "' --episode-column episode --time-column t "
                   "--label-column label --categorical mode --out '",
                   (scratch_ / "csvdata").string(), "'"),
      scratch_);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  r = RunWentwrong(
      absl::StrCat("train --data '", (scratch_ / "csvdata").string(),
                   "' --out '", (scratch_ / "models").string(),
                   "' --engine crf-lbfgs,hmm"),
      scratch_);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  r = RunWentwrong(
      absl::StrCat("eval --data '", (scratch_ / "csvdata").string(),
                   "' --out '", (scratch_ / "csvreport").string(),
                   "' --engines crf-lbfgs,hmm --splits 2 --quiet"),
      scratch_);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const nlohmann::json j = nlohmann::json::parse(
      testing::Slurp(scratch_ / "csvreport/results.json"));
  EXPECT_EQ(j["classes"], nlohmann::json::array({"SAFE", "FAULT"}));
  EXPECT_GT(j["engines"]["crf-lbfgs"]["steps"]["FAULT"]["f1"]["mean"], 0.8);
  // Six FAULT episodes: round(0.8 * 6) = 5 train, one is tested per split.
  EXPECT_EQ(j["engines"]["crf-lbfgs"]["cases"]["episodes"], 2);
}

}  // namespace
}  // namespace wentwrong::cli
