// `wentwrong promote`'s refusals: each names what was wrong and writes no
// version. (The loop that promotes is tests/clients/cli/loop_test.cc.)
#include <filesystem>
#include <fstream>
#include <string>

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

class PromoteCommandTest : public ::testing::Test {
 protected:
  void SetUp() override {
    scratch_ = testing::ScratchDir();
    ASSERT_EQ(RunWentwrong(absl::StrCat("simulate --seed 3 --episodes-dis 2 "
                                        "--episodes-loc 2 --episodes-tower 2 "
                                        "--out '",
                                        (scratch_ / "base").string(), "'"),
                           scratch_)
                  .exit_code,
              0);
    const testing::CommandResult trained = RunWentwrong(
        absl::StrCat("train --engine crf-arow --param epochs=2 --data '",
                     (scratch_ / "base").string(), "' --out '",
                     (scratch_ / "models").string(), "' --name default"),
        scratch_);
    ASSERT_EQ(trained.exit_code, 0) << trained.err;
  }
  void TearDown() override { fs::remove_all(scratch_); }

  testing::CommandResult Promote(const std::string& flags) {
    return RunWentwrong(
        absl::StrCat("promote --models '", (scratch_ / "models").string(), "' ",
                     flags),
        scratch_);
  }
  std::string Store() const {
    return absl::StrCat("--store 'sqlite:", (scratch_ / "e.db").string(), "'");
  }
  fs::path Manifest() const {
    for (const auto& e : fs::directory_iterator(scratch_ / "models/default")) {
      return e.path() / "MANIFEST";
    }
    return {};
  }
  size_t Versions() const {
    size_t n = 0;
    for ([[maybe_unused]] const auto& e :
         fs::directory_iterator(scratch_ / "models/default")) {
      ++n;
    }
    return n;
  }

  fs::path scratch_;
};

TEST_F(PromoteCommandTest, TrainRecordsItsDataInTheManifest) {
  const nlohmann::json m = nlohmann::json::parse(testing::Slurp(Manifest()));
  ASSERT_TRUE(m.contains("data"));
  EXPECT_EQ(m["data"]["path"], (scratch_ / "base").string());
  EXPECT_EQ(m["data"]["episodes"], 6);
  EXPECT_THAT(m["data"]["hash"].get<std::string>(), HasSubstr("fnv1a64:"));
  EXPECT_THAT(m["data"]["source"].get<std::string>(),
              HasSubstr("wentwrong simulate --seed 3"));
}

TEST_F(PromoteCommandTest, UnknownModelSet) {
  const auto r = Promote(Store() + " --model-set nosuch");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.err, HasSubstr("--model-set nosuch"));
}

TEST_F(PromoteCommandTest, StoreUnreachable) {
  const auto r = Promote(
      "--store 'postgresql://postgres:secret@127.0.0.1:1/none' --model-set "
      "default");
  EXPECT_EQ(r.exit_code, 1) << r.err;
  EXPECT_THAT(r.err, HasSubstr("--store the PostgreSQL store"));
  EXPECT_THAT(r.err, ::testing::Not(HasSubstr("secret")));
  EXPECT_EQ(Versions(), 1u);
}

TEST_F(PromoteCommandTest, TooFewLabelledEpisodes) {
  const auto r = Promote(Store() + " --min-holdout 3");
  EXPECT_EQ(r.exit_code, 1) << r.err;
  EXPECT_THAT(r.err, HasSubstr("0 labelled episodes held out"));
  EXPECT_THAT(r.err, HasSubstr("--min-holdout wants at least 3"));
  EXPECT_EQ(Versions(), 1u);
}

TEST_F(PromoteCommandTest, NoRecordOfTheTrainingData) {
  nlohmann::ordered_json m =
      nlohmann::ordered_json::parse(testing::Slurp(Manifest()));
  m.erase("data");
  std::ofstream(Manifest()) << m.dump(2);
  const auto r = Promote(Store());
  EXPECT_EQ(r.exit_code, 1) << r.err;
  EXPECT_THAT(r.err, HasSubstr("pass --data DIR"));
}

TEST_F(PromoteCommandTest, RecordedDataThatChanged) {
  ASSERT_EQ(RunWentwrong(absl::StrCat("simulate --seed 4 --episodes-dis 1 "
                                      "--episodes-loc 1 --episodes-tower 1 "
                                      "--out '",
                                      (scratch_ / "base").string(), "'"),
                         scratch_)
                .exit_code,
            0);
  const auto r = Promote(Store());
  EXPECT_EQ(r.exit_code, 1) << r.err;
  EXPECT_THAT(r.err, HasSubstr("is not the data"));
}

TEST_F(PromoteCommandTest, BadFlags) {
  EXPECT_EQ(Promote(Store() + " --holdout-every 1").exit_code, 2);
  EXPECT_EQ(Promote(Store() + " --min-holdout 0").exit_code, 2);
  const auto r = Promote("--store mysql://x");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_THAT(r.err, HasSubstr("mysql"));
}

}  // namespace
}  // namespace wentwrong::cli
