// End-to-end tests of `wentwrong train`.
#include <filesystem>
#include <opencv2/imgcodecs.hpp>

#include "absl/strings/str_cat.h"
#include "engine/model/model_set.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/clients/cli/command_runner.h"

namespace wentwrong::cli {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;
using testing::RunWentwrong;

class TrainCommandTest : public ::testing::Test {
 protected:
  void SetUp() override {
    scratch_ = testing::ScratchDir();
    data_ = testing::SampleData(scratch_);
  }
  void TearDown() override { fs::remove_all(scratch_); }

  std::string Train(const std::string& flags) {
    return absl::StrCat("train --data '", data_.string(), "' --out '",
                        (scratch_ / "models").string(), "' ", flags);
  }

  fs::path scratch_, data_;
};

TEST_F(TrainCommandTest, TrainsEveryEngineIntoANewCompleteVersion) {
  const testing::CommandResult r =
      RunWentwrong(Train("--engine all --epochs 3 --param hidden=8"), scratch_);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("model set default version "));
  EXPECT_THAT(r.err, HasSubstr("lstm  epoch 3/3"));
  absl::StatusOr<model::ModelSetVersion> set =
      model::FindNewestComplete(scratch_ / "models", "default");
  ASSERT_TRUE(set.ok()) << set.status();
  ASSERT_EQ(set->bundles.size(), 5u);  // lstm, hmm, crf-lbfgs, crf-arow, forest
  EXPECT_EQ(set->bundles[0].engine(), "lstm");
  EXPECT_EQ(set->bundles[0].provenance().epochs(), 3u);
  EXPECT_EQ(set->bundles[0].hyperparameters().at("hidden"), 8);
  for (const v1::ModelBundle& b : set->bundles) {
    const fs::path csv = set->dir / absl::StrCat(b.engine(), ".curve.csv");
    EXPECT_THAT(testing::Slurp(csv), HasSubstr("epoch,loss,f1")) << csv;
    const cv::Mat png = cv::imread(
        (set->dir / absl::StrCat(b.engine(), ".curve.png")).string());
    EXPECT_FALSE(png.empty()) << b.engine();
  }
}

TEST_F(TrainCommandTest, SecondRunWritesANewerVersion) {
  ASSERT_EQ(RunWentwrong(Train("--engine hmm --name m"), scratch_).exit_code,
            0);
  const testing::CommandResult r =
      RunWentwrong(Train("--engine crf-arow --name m --epochs 2"), scratch_);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  absl::StatusOr<std::vector<std::string>> versions =
      model::ListVersions(scratch_ / "models", "m");
  ASSERT_TRUE(versions.ok());
  ASSERT_EQ(versions->size(), 2u);
  absl::StatusOr<model::ModelSetVersion> set =
      model::FindNewestComplete(scratch_ / "models", "m");
  ASSERT_TRUE(set.ok());
  EXPECT_EQ(set->version, versions->back());
  EXPECT_EQ(set->bundles[0].engine(), "crf-arow");
}

TEST_F(TrainCommandTest, DetectorJoinsTheVersionBesideTheEngines) {
  testing::CommandResult r = RunWentwrong(
      Train("--engine hmm --detector --detector-window 7"), scratch_);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("detector.pb"));
  absl::StatusOr<model::ModelSetVersion> set =
      model::FindNewestComplete(scratch_ / "models", "default");
  ASSERT_TRUE(set.ok()) << set.status();
  ASSERT_EQ(set->bundles.size(), 2u);
  EXPECT_EQ(set->bundles[0].engine(), "hmm");
  EXPECT_EQ(set->bundles[1].engine(), "detector");
  EXPECT_EQ(set->bundles[1].hyperparameters().at("window"), 7);
  r = RunWentwrong(Train("--engine hmm --detector --name bad "
                         "--detector-false-alarm-rate 2"),
                   scratch_);
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.err, HasSubstr("false_alarm_rate"));
  EXPECT_FALSE(model::FindNewestComplete(scratch_ / "models", "bad").ok());
}

TEST_F(TrainCommandTest, SoundClassifierJoinsTheVersionWithItsAccuracy) {
  testing::CommandResult r = RunWentwrong(
      Train("--engine hmm --sound --sound-scenes 12 --sound-folds 2"),
      scratch_);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("truth \\ verdict"));
  EXPECT_THAT(r.out, HasSubstr("sound.pb"));
  absl::StatusOr<model::ModelSetVersion> set =
      model::FindNewestComplete(scratch_ / "models", "default");
  ASSERT_TRUE(set.ok()) << set.status();
  ASSERT_EQ(set->bundles.size(), 2u);
  const v1::ModelBundle& sound = set->bundles[1];
  EXPECT_EQ(sound.engine(), "sound");
  EXPECT_TRUE(sound.blobs().contains("svm"));
  ASSERT_TRUE(sound.provenance().metrics().contains("holdout_accuracy"));
  EXPECT_GT(sound.provenance().metrics().at("holdout_accuracy"), 0.5);
  EXPECT_EQ(sound.provenance().seed(), 1u);
  r = RunWentwrong(Train("--engine hmm --sound --name bad --sound-holdout 1"),
                   scratch_);
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.err, HasSubstr("--sound-holdout"));
  EXPECT_FALSE(model::FindNewestComplete(scratch_ / "models", "bad").ok());
}

TEST_F(TrainCommandTest, BadInputsFailClearlyAndLeaveNoVersion) {
  testing::CommandResult r = RunWentwrong(Train("--engine nope"), scratch_);
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.err, HasSubstr("unknown engine \"nope\""));
  r = RunWentwrong(Train("--engine hmm --param hmm.bogus=1"), scratch_);
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.err, HasSubstr("bogus"));
  r = RunWentwrong(Train("--engine hmm --epochs 3"), scratch_);
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.err, HasSubstr("--epochs"));
  EXPECT_FALSE(model::FindNewestComplete(scratch_ / "models", "default").ok());
  absl::StatusOr<std::vector<std::string>> versions =
      model::ListVersions(scratch_ / "models", "default");
  EXPECT_TRUE(!versions.ok() || versions->empty());

  r = RunWentwrong(
      absl::StrCat("train --data '", (scratch_ / "absent").string(),
                   "' --out '", scratch_.string(), "'"),
      scratch_);
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.err, HasSubstr("absent"));
  r = RunWentwrong("train --engine hmm", scratch_);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_THAT(r.err, HasSubstr("--data"));
}

TEST_F(TrainCommandTest, HelpListsEveryEnginesParameters) {
  const testing::CommandResult r = RunWentwrong("train --help", scratch_);
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_THAT(r.out, HasSubstr("--param epochs (500)"));
  EXPECT_THAT(r.out, HasSubstr("crf-lbfgs:"));
}

}  // namespace
}  // namespace wentwrong::cli
