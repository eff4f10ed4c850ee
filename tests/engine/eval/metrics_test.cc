#include "engine/eval/metrics.h"

#include "engine/eval/summary.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace wentwrong::eval {
namespace {

using ::testing::DoubleNear;
using ::testing::ElementsAre;

TEST(ConfusionMatrixTest, CountsGoldAgainstPredicted) {
  ConfusionMatrix m(3);
  ASSERT_TRUE(m.AddLabels({0, 0, 1, 1, 2, 2}, {0, 1, 1, 1, 0, 2}).ok());
  EXPECT_EQ(m.at(0, 0), 1);
  EXPECT_EQ(m.at(0, 1), 1);
  EXPECT_EQ(m.at(1, 1), 2);
  EXPECT_EQ(m.at(2, 0), 1);
  EXPECT_EQ(m.at(2, 2), 1);
  EXPECT_EQ(m.Total(), 6);
  EXPECT_EQ(m.Correct(), 4);
  EXPECT_EQ(m.RowTotal(0), 2);
  EXPECT_EQ(m.ColumnTotal(1), 3);
  EXPECT_THAT(m.RowNormalised()[0], ElementsAre(0.5, 0.5, 0.0));
}

TEST(ConfusionMatrixTest, BadInputIsRefusedAndAddsNothing) {
  ConfusionMatrix m(2);
  EXPECT_FALSE(m.AddLabels({0, 1}, {0}).ok());
  EXPECT_FALSE(m.AddLabels({0, 1, 0}, {0, 2, 0}).ok());
  EXPECT_FALSE(m.Add(-1, 0).ok());
  EXPECT_FALSE(m.Add(0, 0, -3).ok());
  EXPECT_EQ(m.Total(), 0);
  ConfusionMatrix other(3);
  EXPECT_FALSE(m.Merge(other).ok());
}

TEST(ConfusionMatrixTest, EmptyRowStaysZeroWhenNormalised) {
  ConfusionMatrix m(2);
  ASSERT_TRUE(m.Add(1, 0, 4).ok());
  EXPECT_THAT(m.RowNormalised()[0], ElementsAre(0.0, 0.0));
  EXPECT_THAT(m.RowNormalised()[1], ElementsAre(1.0, 0.0));
}

TEST(ScoreClassesTest, PrecisionRecallF1ByHand) {
  // gold:      0 0 0 0 1 1 1 2
  // predicted: 0 0 1 2 1 1 0 2
  ConfusionMatrix m(3);
  ASSERT_TRUE(
      m.AddLabels({0, 0, 0, 0, 1, 1, 1, 2}, {0, 0, 1, 2, 1, 1, 0, 2}).ok());
  const std::vector<ClassScores> s = ScoreClasses(m);
  // Class 0: tp 2, fp 1, fn 2.
  EXPECT_DOUBLE_EQ(s[0].precision, 2.0 / 3);
  EXPECT_DOUBLE_EQ(s[0].recall, 0.5);
  EXPECT_DOUBLE_EQ(s[0].f1, 2 * (2.0 / 3) * 0.5 / (2.0 / 3 + 0.5));
  EXPECT_EQ(s[0].support, 4);
  // Class 1: tp 2, fp 1, fn 1.
  EXPECT_DOUBLE_EQ(s[1].precision, 2.0 / 3);
  EXPECT_DOUBLE_EQ(s[1].recall, 2.0 / 3);
  // Class 2: tp 1, fp 1, fn 0.
  EXPECT_DOUBLE_EQ(s[2].precision, 0.5);
  EXPECT_DOUBLE_EQ(s[2].recall, 1.0);
  EXPECT_DOUBLE_EQ(s[2].f1, 2.0 / 3);
  for (const ClassScores& c : s) EXPECT_TRUE(c.present);
}

TEST(ScoreClassesTest, ZeroDivisionRules) {
  ConfusionMatrix m(3);
  // Class 1 is gold but never predicted; class 2 never occurs at all.
  ASSERT_TRUE(m.AddLabels({0, 1, 1}, {0, 0, 0}).ok());
  const std::vector<ClassScores> s = ScoreClasses(m);
  EXPECT_TRUE(s[1].present);
  EXPECT_EQ(s[1].precision, 0);
  EXPECT_EQ(s[1].recall, 0);
  EXPECT_EQ(s[1].f1, 0);
  EXPECT_FALSE(s[2].present);
  // Predicted but never gold: precision 0, recall 0, present.
  ConfusionMatrix n(2);
  ASSERT_TRUE(n.AddLabels({0, 0}, {1, 0}).ok());
  const std::vector<ClassScores> t = ScoreClasses(n);
  EXPECT_TRUE(t[1].present);
  EXPECT_EQ(t[1].precision, 0);
  EXPECT_EQ(t[1].recall, 0);
}

TEST(SummariseTest, MeanAndSampleStd) {
  const MeanStd m = Summarise({1, 2, 3, 4});
  EXPECT_DOUBLE_EQ(m.mean, 2.5);
  EXPECT_DOUBLE_EQ(m.std, std::sqrt(5.0 / 3));
  EXPECT_EQ(m.n, 4);
  EXPECT_EQ(Summarise({7}).std, 0);
  EXPECT_EQ(Summarise({}).n, 0);
}

SplitOutcome Outcome(const Labels& gold, const Labels& predicted,
                     double seconds) {
  SplitOutcome s;
  s.steps = ConfusionMatrix(3);
  s.cases = ConfusionMatrix(3);
  s.cases_all = ConfusionMatrix(3);
  s.train_seconds = seconds;
  EXPECT_TRUE(s.steps.AddLabels(gold, predicted).ok());
  return s;
}

TEST(SummariseEngineTest, MeansOverSplitsAndThePapersOverall) {
  std::vector<SplitOutcome> splits;
  // Split 1: perfect. Split 2: class 1 is always called 0.
  splits.push_back(Outcome({0, 1, 2}, {0, 1, 2}, 2.0));
  splits.push_back(Outcome({0, 1, 2}, {0, 0, 2}, 4.0));
  ASSERT_TRUE(splits[0].cases.Add(1, 1).ok());
  ASSERT_TRUE(splits[0].cases.Add(2, 2).ok());
  ASSERT_TRUE(splits[1].cases.Add(1, 0).ok());
  ASSERT_TRUE(splits[1].cases.Add(2, 2).ok());
  absl::StatusOr<EngineSummary> s = SummariseEngine("x", 3, splits);
  ASSERT_TRUE(s.ok()) << s.status();
  // Class 1 recall: 1 then 0.
  EXPECT_DOUBLE_EQ(s->classes[1].recall.mean, 0.5);
  EXPECT_DOUBLE_EQ(s->classes[1].recall.std, std::sqrt(0.5));
  // Class 0 precision: 1 then 0.5.
  EXPECT_DOUBLE_EQ(s->classes[0].precision.mean, 0.75);
  // Overall = mean of the class means and mean of the class stds.
  const double mean_of_means =
      (s->classes[0].f1.mean + s->classes[1].f1.mean + s->classes[2].f1.mean) /
      3;
  const double mean_of_stds =
      (s->classes[0].f1.std + s->classes[1].f1.std + s->classes[2].f1.std) / 3;
  EXPECT_DOUBLE_EQ(s->overall.f1.mean, mean_of_means);
  EXPECT_DOUBLE_EQ(s->overall.f1.std, mean_of_stds);
  EXPECT_EQ(s->steps.at(1, 0), 1);
  EXPECT_EQ(s->steps.Total(), 6);
  EXPECT_DOUBLE_EQ(s->case_accuracy.mean, 0.75);
  EXPECT_EQ(s->case_all_accuracy.n, 0);  // no split had any
  EXPECT_DOUBLE_EQ(s->train_seconds.mean, 3.0);
}

TEST(SummariseEngineTest, AbsentClassDoesNotCountForItsSplit) {
  std::vector<SplitOutcome> splits;
  splits.push_back(Outcome({0, 2}, {0, 2}, 1));  // class 1 absent
  splits.push_back(Outcome({0, 1}, {0, 0}, 1));
  absl::StatusOr<EngineSummary> s = SummariseEngine("x", 3, splits);
  ASSERT_TRUE(s.ok());
  EXPECT_EQ(s->classes[1].f1.n, 1);
  EXPECT_EQ(s->classes[1].f1.mean, 0);
  EXPECT_EQ(s->classes[2].f1.n, 1);
  EXPECT_EQ(s->classes[2].f1.mean, 1);
}

TEST(SummariseEngineTest, RefusesNothingOrMismatchedSizes) {
  EXPECT_FALSE(SummariseEngine("x", 3, {}).ok());
  std::vector<SplitOutcome> splits;
  splits.push_back(Outcome({0}, {0}, 1));
  EXPECT_FALSE(SummariseEngine("x", 4, splits).ok());
}

}  // namespace
}  // namespace wentwrong::eval
