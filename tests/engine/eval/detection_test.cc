#include "engine/eval/detection.h"

#include <optional>
#include <vector>

#include "engine/eval/protocol.h"
#include "gtest/gtest.h"
#include "tests/engine/train/toy_dataset.h"

namespace wentwrong::eval {
namespace {

constexpr int kNominal = static_cast<int>(DetectionMethod::kNominal);

EpisodeDetection Episode(std::optional<double> onset,
                         std::optional<double> first,
                         std::optional<double> after,
                         const std::string& cause = "LOC") {
  EpisodeDetection e;
  e.cause = onset.has_value() ? cause : "SAFE";
  e.onset_t = onset;
  e.methods[kNominal].first_t = first;
  e.methods[kNominal].after_onset_t = after;
  return e;
}

TEST(SummariseMethodTest, CountsDetectionsDelaysAndFalseAlarms) {
  const std::vector<std::vector<EpisodeDetection>> splits = {
      {
          Episode(10.0, 10.5, 10.5),        // detected after 0.5 s
          Episode(10.0, 7.0, 12.0),         // early alarm, detected after 2 s
          Episode(10.0, 9.5, 11.0, "DIS"),  // 0.5 s early: tolerated
          Episode(std::nullopt, 3.0, std::nullopt),  // safe, alarmed
      },
      {
          Episode(5.0, std::nullopt, std::nullopt, "DIS"),    // missed
          Episode(std::nullopt, std::nullopt, std::nullopt),  // safe, quiet
      }};
  const DetectionFigures f =
      SummariseMethod(DetectionMethod::kNominal, splits, 1.0);
  EXPECT_EQ(f.method, "nominal");
  EXPECT_EQ(f.anomalous_episodes, 4);
  EXPECT_EQ(f.safe_episodes, 2);
  EXPECT_EQ(f.detected, 3);
  EXPECT_DOUBLE_EQ(f.detection_rate, 0.75);
  EXPECT_NEAR(f.delay_mean_s, (0.5 + 2.0 + 1.0) / 3, 1e-12);
  EXPECT_DOUBLE_EQ(f.delay_median_s, 1.0);
  EXPECT_EQ(f.safe_alarmed, 1);
  EXPECT_DOUBLE_EQ(f.safe_false_alarm_rate, 0.5);
  EXPECT_EQ(f.early, 1);
  EXPECT_DOUBLE_EQ(f.early_false_alarm_rate, 0.25);
  // By cause, in name order: DIS (1 s delay, one missed), LOC (0.5, 2 s).
  ASSERT_EQ(f.by_cause.size(), 2u);
  EXPECT_EQ(f.by_cause[0].cause, "DIS");
  EXPECT_EQ(f.by_cause[0].episodes, 2);
  EXPECT_EQ(f.by_cause[0].detected, 1);
  EXPECT_DOUBLE_EQ(f.by_cause[0].detection_rate, 0.5);
  EXPECT_DOUBLE_EQ(f.by_cause[0].delay_mean_s, 1.0);
  EXPECT_EQ(f.by_cause[1].cause, "LOC");
  EXPECT_EQ(f.by_cause[1].detected, 2);
  EXPECT_DOUBLE_EQ(f.by_cause[1].delay_mean_s, 1.25);
  EXPECT_DOUBLE_EQ(f.by_cause[1].delay_median_s, 1.25);
  // The other methods saw nothing.
  const DetectionFigures rules =
      SummariseMethod(DetectionMethod::kRules, splits, 1.0);
  EXPECT_EQ(rules.detected, 0);
  EXPECT_EQ(rules.delay_mean_s, 0);
  EXPECT_EQ(rules.safe_alarmed, 0);
}

TEST(SummariseMethodTest, EmptySplitsGiveZeroRates) {
  const DetectionFigures f = SummariseMethod(DetectionMethod::kCombined, {}, 1);
  EXPECT_EQ(f.method, "combined");
  EXPECT_EQ(f.detection_rate, 0);
  EXPECT_EQ(f.safe_false_alarm_rate, 0);
}

TEST(DetectOnSplitTest, FindsThePlantedAnomalyAfterItsOnset) {
  const Dataset d = testing::ToyDataset(12, 60);
  std::vector<int> train, test;
  for (int i = 0; i < static_cast<int>(d.episodes.size()); ++i) {
    (i % 3 == 0 ? test : train).push_back(i);
  }
  DetectionOptions options;
  options.detector.window = 3;
  options.detector.false_alarm_rate = 0.01;
  double seconds = -1;
  auto r = DetectOnSplit(d, train, test, 1, options, &seconds);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_GE(seconds, 0);
  ASSERT_EQ(r->size(), test.size());
  int anomalous = 0, detected = 0;
  for (size_t i = 0; i < r->size(); ++i) {
    const EpisodeDetection& e = (*r)[i];
    EXPECT_EQ(e.id, d.episodes[test[i]].info.id());
    EXPECT_EQ(e.cause, d.episodes[test[i]].info.cause());
    EXPECT_EQ(e.onset_t.has_value(),
              d.episodes[test[i]].info.cause() != "SAFE");
    // Generic observations: no rule applies.
    EXPECT_FALSE(e.methods[1].first_t.has_value());
    EXPECT_EQ(e.methods[2].first_t, e.methods[0].first_t);
    if (!e.onset_t.has_value()) continue;
    ++anomalous;
    if (e.methods[0].after_onset_t.has_value()) {
      ++detected;
      EXPECT_GE(*e.methods[0].after_onset_t, *e.onset_t);
    }
  }
  EXPECT_EQ(anomalous, 8);
  EXPECT_GE(detected, 7);
}

TEST(RunEvaluationDetectionTest, ReportsEveryMethodUnlessDisabled) {
  const Dataset d = testing::ToyDataset();
  EvalOptions o;
  o.split.splits = 2;
  o.split.train_fraction = 0.67;
  o.engines = {"hmm"};
  o.detection.detector.window = 3;
  auto r = RunEvaluation(d, o);
  ASSERT_TRUE(r.ok()) << r.status();
  ASSERT_TRUE(r->detection.has_value());
  ASSERT_EQ(r->detection->methods.size(), 3u);
  EXPECT_EQ(r->detection->window, 3);
  for (const DetectionFigures& f : r->detection->methods) {
    EXPECT_EQ(f.anomalous_episodes, 2 * 4) << f.method;
    EXPECT_EQ(f.safe_episodes, 2 * 2) << f.method;
  }
  EXPECT_GT(r->detection->methods[0].detection_rate, 0.5);
  o.detection.enabled = false;
  r = RunEvaluation(d, o);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_FALSE(r->detection.has_value());
}

TEST(RunEvaluationDetectionTest, DetectorErrorsNameTheSplit) {
  const Dataset d = testing::ToyDataset();
  EvalOptions o;
  o.split.splits = 2;
  o.engines = {"hmm"};
  o.detection.detector.states = 9;
  auto r = RunEvaluation(d, o);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("split 1, detector"), std::string::npos)
      << r.status();
}

}  // namespace
}  // namespace wentwrong::eval
