// The detector on generic streams: one model and threshold per value of a
// categorical context column, thresholds bounded per safe run, and the
// window and per-step rate chosen on the training episodes (tune).
#include <cmath>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include "engine/detect/detector.h"
#include "engine/features/encoder.h"
#include "gtest/gtest.h"

namespace wentwrong::detect {
namespace {

constexpr int kSteps = 200;
constexpr int kOnset = 160;

// A generic data set with numeric columns "a", "b" and a categorical
// "phase" that alternates between "reach" (a ~ N(0, 1)) and "carry" (a ~
// N(3, 1)) every 40 steps. In an anomalous episode, from step kOnset on
// (a "reach" stretch), "a" takes the "carry" level: a value that is common
// in the run, but not in its phase.
Dataset Phased(int safe_episodes, int anomalous_episodes, uint64_t seed) {
  Dataset d;
  d.info.set_name("phased");
  d.info.add_classes("SAFE");
  d.info.add_classes("SHIFT");
  d.info.set_observation_kind(kGenericKind);
  d.info.add_numeric_names("a");
  d.info.add_numeric_names("b");
  v1::CategoricalColumn* phase = d.info.add_categorical();
  phase->set_name("phase");
  phase->add_values("carry");
  phase->add_values("reach");
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal(0, 1);
  for (int e = 0; e < safe_episodes + anomalous_episodes; ++e) {
    const bool anomalous = e >= safe_episodes;
    Episode ep;
    ep.info.set_id("p" + std::to_string(e));
    ep.info.set_cause(anomalous ? "SHIFT" : "SAFE");
    ep.info.set_steps(kSteps);
    if (anomalous) {
      ep.info.set_onset_step(kOnset);
      ep.info.set_onset_t(kOnset * 0.1);
    }
    double noise = 0;
    for (int t = 0; t < kSteps; ++t) {
      noise = 0.5 * noise + 0.87 * normal(rng);
      const bool carry = (t / 40) % 2 == 1;
      const bool bad = anomalous && t >= kOnset;
      v1::EpisodeStep& step = ep.steps.emplace_back();
      v1::Observation* o = step.mutable_observation();
      o->set_t(t * 0.1);
      v1::GenericObservation* g = o->mutable_generic();
      (*g->mutable_numeric())["a"] = noise + (carry || bad ? 3.0 : 0.0);
      (*g->mutable_numeric())["b"] = normal(rng);
      (*g->mutable_categorical())["phase"] = carry ? "carry" : "reach";
      step.set_label(bad ? "SHIFT" : "SAFE");
    }
    d.episodes.push_back(std::move(ep));
  }
  return d;
}

std::vector<int> Range(int from, int to) {
  std::vector<int> out;
  for (int i = from; i < to; ++i) out.push_back(i);
  return out;
}

struct Alarms {
  int safe_runs_fired = 0;  // episodes (or prefixes) with a step before
  int anomalies_found = 0;  // anomalous episodes with a step from onset on
};

// Runs the detector of `bundle` over every episode of `data` as a session
// does, and counts the episodes it fires in before and after the onset.
Alarms RunDetector(const v1::ModelBundle& bundle, const Dataset& data) {
  auto detector = NominalDetector::Load(bundle);
  EXPECT_TRUE(detector.ok()) << detector.status();
  auto encoder = FeatureEncoder::Create(bundle.schema());
  EXPECT_TRUE(encoder.ok()) << encoder.status();
  Alarms alarms;
  for (const Episode& e : data.episodes) {
    auto x = EncodeEpisode(**encoder, e);
    EXPECT_TRUE(x.ok()) << x.status();
    auto state = (*detector)->NewState();
    const int onset = e.info.has_onset_step() ? e.info.onset_step() : kSteps;
    bool before = false, after = false;
    for (int t = 0; t < kSteps; ++t) {
      const bool fired = state->Step(x->row(t).data(), 0) > 0;
      (t < onset ? before : after) |= fired;
    }
    alarms.safe_runs_fired += before;
    alarms.anomalies_found += after;
  }
  return alarms;
}

TEST(ContextDetectorTest, OneModelPerPhaseFindsAShiftThatIsNormalElsewhere) {
  const Dataset train = Phased(30, 0, 1);
  const Dataset test = Phased(0, 20, 2);
  // Thresholds that follow each phase through its first steps (the window
  // of a new phase still holds the last one's steps).
  DetectorTrainOptions binned;
  binned.threshold_bins = 4;
  auto per_phase = TrainDetector(train, Range(0, 30), binned);
  ASSERT_TRUE(per_phase.ok()) << per_phase.status();
  // The contexts are the phase's two values and "none".
  ASSERT_TRUE(per_phase->parameters().contains("context_feature"));
  EXPECT_EQ(per_phase->parameters().at("context_feature").values_size(), 2);
  EXPECT_EQ(per_phase->parameters().at("shared").values_size(), 3);
  EXPECT_TRUE(per_phase->hyperparameters().contains("threshold.2"));
  EXPECT_TRUE(per_phase->hyperparameters().contains("threshold.2.0"));
  const Alarms found = RunDetector(*per_phase, test);
  EXPECT_GE(found.anomalies_found, 18);
  EXPECT_LE(found.safe_runs_fired, 4);

  // One model of every step sees a value of "a" it has seen half the time.
  DetectorTrainOptions pooled = binned;
  pooled.context_column = kNoContextColumn;
  auto one = TrainDetector(train, Range(0, 30), pooled);
  ASSERT_TRUE(one.ok()) << one.status();
  EXPECT_FALSE(one->parameters().contains("context_feature"));
  EXPECT_LT(RunDetector(*one, test).anomalies_found, found.anomalies_found - 5);
  // One threshold per phase is set by the transients after a change.
  auto static_thresholds = TrainDetector(train, Range(0, 30), {});
  ASSERT_TRUE(static_thresholds.ok()) << static_thresholds.status();
  EXPECT_LT(RunDetector(*static_thresholds, test).anomalies_found,
            found.anomalies_found - 5);
}

TEST(ContextDetectorTest, RunBoundCapsTheSafeRunsThatFire) {
  const Dataset train = Phased(40, 0, 3);
  const Dataset fresh = Phased(40, 0, 4);
  // A per-step rate of 0.05 fires in nearly every run of 200 steps ...
  DetectorTrainOptions steps_only;
  steps_only.false_alarm_rate = 0.05;
  steps_only.run_false_alarm_rate = 0;
  auto loose = TrainDetector(train, Range(0, 40), steps_only);
  ASSERT_TRUE(loose.ok()) << loose.status();
  EXPECT_GT(RunDetector(*loose, fresh).safe_runs_fired, 30);
  EXPECT_GT(
      loose->provenance().metrics().at("calibration_run_false_alarm_rate"),
      0.8);
  // ... the run bound raises the thresholds until at most 1 in 10 of the
  // held-out calibration runs fires, and about that many fresh runs do.
  DetectorTrainOptions bounded = steps_only;
  bounded.run_false_alarm_rate = 0.1;
  auto b = TrainDetector(train, Range(0, 40), bounded);
  ASSERT_TRUE(b.ok()) << b.status();
  EXPECT_LE(b->provenance().metrics().at("calibration_run_false_alarm_rate"),
            0.1);
  EXPECT_LE(RunDetector(*b, fresh).safe_runs_fired, 10);
  // A per-step rate that already meets the bound is left alone.
  DetectorTrainOptions strict;
  strict.false_alarm_rate = 0.0005;
  strict.run_false_alarm_rate = 0;
  auto s0 = TrainDetector(train, Range(0, 40), strict);
  strict.run_false_alarm_rate = 0.9;
  auto s1 = TrainDetector(train, Range(0, 40), strict);
  ASSERT_TRUE(s0.ok() && s1.ok());
  EXPECT_EQ(s0->hyperparameters().at("threshold.1"),
            s1->hyperparameters().at("threshold.1"));
}

TEST(ContextDetectorTest, TuneChoosesOnHeldOutTrainingEpisodes) {
  // Training episodes with anomalies: tune scores each grid pair on the
  // held-out ones of the calibration folds.
  const Dataset train = Phased(20, 20, 5);
  DetectorTrainOptions o;
  o.tune = true;
  o.window = 40;  // a poor start: as long as the whole shift
  auto b = TrainDetector(train, Range(0, 40), o);
  ASSERT_TRUE(b.ok()) << b.status();
  EXPECT_EQ(b->hyperparameters().at("tuned"), 1);
  const double window = b->hyperparameters().at("window");
  EXPECT_TRUE(window == 5 || window == 10 || window == 20 || window == 40);
  const auto& metrics = b->provenance().metrics();
  EXPECT_GE(metrics.at("tune_heldout_detection"), 0.9);
  EXPECT_LE(metrics.at("tune_heldout_run_false_alarm_rate"), 0.1);
  const Alarms found = RunDetector(*b, Phased(10, 20, 6));
  EXPECT_GE(found.anomalies_found, 18);
  EXPECT_LE(found.safe_runs_fired, 6);

  // Without anomalous training episodes there is nothing to choose by.
  auto plain = TrainDetector(train, Range(0, 20), o);
  ASSERT_TRUE(plain.ok()) << plain.status();
  EXPECT_EQ(plain->hyperparameters().at("tuned"), 0);
  EXPECT_EQ(plain->hyperparameters().at("window"), 40);
  o.calibration_folds = 1;
  auto refused = TrainDetector(train, Range(0, 40), o);
  ASSERT_FALSE(refused.ok());
  EXPECT_NE(refused.status().message().find("calibration_folds"),
            std::string::npos);
}

TEST(ContextDetectorTest, RefusesABadContextColumnOrTensor) {
  const Dataset train = Phased(6, 0, 7);
  DetectorTrainOptions o;
  o.context_column = "grip";
  auto b = TrainDetector(train, Range(0, 6), o);
  ASSERT_FALSE(b.ok());
  EXPECT_NE(b.status().message().find("grip"), std::string::npos);
  o.run_false_alarm_rate = 1;
  o.context_column.clear();
  b = TrainDetector(train, Range(0, 6), o);
  ASSERT_FALSE(b.ok());
  EXPECT_NE(b.status().message().find("run_false_alarm_rate"),
            std::string::npos);

  auto good = TrainDetector(train, Range(0, 6), {});
  ASSERT_TRUE(good.ok()) << good.status();
  v1::ModelBundle bad = *good;
  (*bad.mutable_parameters())["context_feature"].set_values(0, 0);  // "a"
  auto d = NominalDetector::Load(bad);
  ASSERT_FALSE(d.ok());
  EXPECT_NE(d.status().message().find("context_feature"), std::string::npos);
  bad = *good;
  (*bad.mutable_parameters())["context_feature"].add_values(1);
  (*bad.mutable_parameters())["context_feature"].add_shape(0);
  EXPECT_FALSE(NominalDetector::Load(bad).ok());
  bad = *good;
  bad.mutable_hyperparameters()->erase("threshold.2");
  d = NominalDetector::Load(bad);
  ASSERT_FALSE(d.ok());
  EXPECT_NE(d.status().message().find("threshold.2"), std::string::npos);
}

}  // namespace
}  // namespace wentwrong::detect
