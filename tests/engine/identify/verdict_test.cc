// The episode's answer from its engines' verdicts and its detection: the
// consensus, its ties, the UNKNOWN rule, the detection gate and the weights.
#include "engine/identify/verdict.h"

#include <gtest/gtest.h>

namespace wentwrong {
namespace {

EngineVerdict V(const std::string& engine, int cause, int onset,
                double confidence) {
  EngineVerdict v;
  v.engine = engine;
  v.cause = cause;
  v.onset_step = onset;
  v.confidence = confidence;
  return v;
}

TEST(VerdictOfTest, VotesOnsetAndConfidenceFromTheLabelling) {
  Labelling l;
  l.labels = {0, 0, 2, 2, 2, 2};
  l.posteriors.resize(6, 3);
  for (int t = 0; t < 6; ++t) {
    const bool anomalous = t >= 2;
    l.posteriors(t, 0) = anomalous ? 0.2f : 0.9f;
    l.posteriors(t, 1) = 0.05f;
    l.posteriors(t, 2) = anomalous ? 0.75f : 0.05f;
  }
  const EngineVerdict v = VerdictOf("hmm", l, 3, {});
  EXPECT_EQ(v.engine, "hmm");
  EXPECT_EQ(v.cause, 2);
  EXPECT_EQ(v.onset_step, 2);
  EXPECT_EQ(v.votes, (std::vector<int>{2, 0, 4}));
  EXPECT_NEAR(v.confidence, 0.75, 1e-6);  // over the steps from the onset
  l.labels = {0, 0, 0, 0, 0, 2};          // too few steps: safe
  const EngineVerdict safe = VerdictOf("hmm", l, 3, {});
  EXPECT_EQ(safe.cause, kSafeClass);
  EXPECT_EQ(safe.onset_step, -1);
  EXPECT_NEAR(safe.confidence, (2 * 0.9 + 4 * 0.2) / 6, 1e-6);
  EXPECT_EQ(NoVerdict("lstm", 3).votes, (std::vector<int>{0, 0, 0}));
}

TEST(DecideAnswerTest, MajorityWithTheMostConfidentOnset) {
  const std::vector<EngineVerdict> verdicts = {
      V("a", 1, 40, 0.6), V("b", 1, 30, 0.9), V("c", 2, 10, 0.99)};
  const EpisodeAnswer answer = DecideAnswer(verdicts, 35, true, {});
  EXPECT_EQ(answer.cause, 1);
  EXPECT_EQ(answer.onset_step, 30);
}

TEST(DecideAnswerTest, TiesGoToTheEarliestOnsetThenEngineOrder) {
  EXPECT_EQ(
      DecideAnswer({V("a", 1, 40, 0.9), V("b", 2, 30, 0.9)}, 0, true, {}).cause,
      2);
  EXPECT_EQ(
      DecideAnswer({V("a", 1, 30, 0.9), V("b", 2, 30, 0.9)}, 0, true, {}).cause,
      1);
}

// The paper's gate: engines_detect off.
VerdictOptions PaperGate() {
  VerdictOptions options;
  options.engines_detect = false;
  return options;
}

TEST(DecideAnswerTest, NothingDetectedUnderADetectorIsSafe) {
  const std::vector<EngineVerdict> verdicts = {V("a", 1, 40, 0.9),
                                               V("b", 1, 30, 0.9)};
  EXPECT_EQ(DecideAnswer(verdicts, std::nullopt, true, PaperGate()).cause,
            kSafeClass);
  EXPECT_EQ(DecideAnswer(verdicts, std::nullopt, true, PaperGate()).onset_step,
            -1);
  // Without a detector, or without require_detection, the consensus stands.
  EXPECT_EQ(DecideAnswer(verdicts, std::nullopt, false, {}).cause, 1);
  VerdictOptions lax = PaperGate();
  lax.require_detection = false;
  EXPECT_EQ(DecideAnswer(verdicts, std::nullopt, true, lax).cause, 1);
  // The default gate lets most confident engines detect.
  EXPECT_EQ(DecideAnswer(verdicts, std::nullopt, true, {}).cause, 1);
}

TEST(DecideAnswerTest, EnginesDetectWhenMostAreConfidentOfAnAnomaly) {
  VerdictOptions options;  // engines_detect: the default
  // Three of four confident of an anomaly: detected by the engines; the
  // cause is the consensus of those three.
  const std::vector<EngineVerdict> most = {
      V("a", 2, 40, 0.9), V("b", 1, 30, 0.8), V("c", 2, 35, 0.7),
      V("d", kSafeClass, -1, 0.9)};
  EXPECT_EQ(DecideAnswer(most, std::nullopt, true, options).cause, 2);
  EXPECT_EQ(DecideAnswer(most, std::nullopt, true, options).onset_step, 40);
  // Off: the gate holds.
  EXPECT_EQ(DecideAnswer(most, std::nullopt, true, PaperGate()).cause,
            kSafeClass);
  // Half is not more than half; an unconfident verdict does not count.
  const std::vector<EngineVerdict> half = {
      V("a", 2, 40, 0.9), V("b", 2, 30, 0.4), V("c", kSafeClass, -1, 0.9),
      V("d", 1, 20, 0.8)};
  EXPECT_EQ(DecideAnswer(half, std::nullopt, true, options).cause, kSafeClass);
  // Weighted: the weights decide what "most" is.
  options.rule = ConsensusRule::kWeighted;
  options.weights = {{"a", 3.0}};
  EXPECT_EQ(DecideAnswer(half, std::nullopt, true, options).cause, 2);
}

TEST(DecideAnswerTest, DetectedButSafeConsensusTakesTheConfidentAnomalies) {
  const std::vector<EngineVerdict> verdicts = {
      V("a", kSafeClass, -1, 0.9), V("b", kSafeClass, -1, 0.9),
      V("c", 2, 12, 0.7), V("d", 1, 10, 0.3)};
  const EpisodeAnswer answer = DecideAnswer(verdicts, 11, true, {});
  EXPECT_EQ(answer.cause, 2);  // d is not confident enough to count
  EXPECT_EQ(answer.onset_step, 12);
}

TEST(DecideAnswerTest, DetectedWithNoConfidentEngineIsUnknown) {
  const std::vector<EngineVerdict> verdicts = {V("a", kSafeClass, -1, 0.9),
                                               V("b", 1, 10, 0.4)};
  const EpisodeAnswer answer = DecideAnswer(verdicts, 17, true, {});
  EXPECT_EQ(answer.cause, kUnknownClass);
  EXPECT_EQ(answer.onset_step, 17);
  VerdictOptions lax;
  lax.unknown_confidence = 0.4;
  EXPECT_EQ(DecideAnswer(verdicts, 17, true, lax).cause, 1);
  // No engine at all: nothing is confident.
  EXPECT_EQ(DecideAnswer({}, 3, true, {}).cause, kUnknownClass);
  EXPECT_EQ(DecideAnswer({}, std::nullopt, false, {}).cause, kSafeClass);
}

TEST(DecideAnswerTest, WeightsCountOnlyUnderTheWeightedRule) {
  const std::vector<EngineVerdict> verdicts = {
      V("a", 1, 30, 0.9), V("b", 1, 30, 0.9), V("c", 2, 40, 0.9)};
  VerdictOptions options;
  options.weights = {{"a", 0.5}, {"b", 0.5}, {"c", 2.0}};
  EXPECT_EQ(DecideAnswer(verdicts, 0, true, options).cause, 1);
  options.rule = ConsensusRule::kWeighted;
  EXPECT_EQ(DecideAnswer(verdicts, 0, true, options).cause, 2);
  // An engine without a weight counts 1.
  options.weights = {{"c", 1.5}};
  EXPECT_EQ(DecideAnswer(verdicts, 0, true, options).cause, 1);
}

TEST(CheckVerdictOptionsTest, NamesWhatIsWrong) {
  EXPECT_EQ(CheckVerdictOptions({}), "");
  VerdictOptions bad;
  bad.unknown_confidence = 1.5;
  EXPECT_NE(CheckVerdictOptions(bad).find("unknown_confidence"),
            std::string::npos);
  bad = {};
  bad.weights = {{"lstm", -1}};
  EXPECT_NE(CheckVerdictOptions(bad).find("lstm"), std::string::npos);
}

}  // namespace
}  // namespace wentwrong
