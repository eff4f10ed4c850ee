#include "engine/detect/detector.h"

#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "engine/features/encoder.h"
#include "engine/model/bundle_file.h"
#include "gtest/gtest.h"

namespace wentwrong::detect {
namespace {

// A generic data set of two numeric columns: nominal steps draw both from
// N(0, 1) with a little memory; anomalous episodes switch column "a" to
// N(4, 1) at step `onset` and label the rest ANOMALY.
Dataset Planted(int safe_episodes, int anomalous_episodes, uint64_t seed) {
  Dataset d;
  d.info.set_name("planted");
  d.info.add_classes("SAFE");
  d.info.add_classes("ANOMALY");
  d.info.set_observation_kind(kGenericKind);
  d.info.add_numeric_names("a");
  d.info.add_numeric_names("b");
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal(0, 1);
  const int steps = 120;
  const int onset = 60;
  for (int e = 0; e < safe_episodes + anomalous_episodes; ++e) {
    const bool anomalous = e >= safe_episodes;
    Episode ep;
    ep.info.set_id("e" + std::to_string(e));
    ep.info.set_cause(anomalous ? "ANOMALY" : "SAFE");
    ep.info.set_steps(steps);
    if (anomalous) {
      ep.info.set_onset_step(onset);
      ep.info.set_onset_t(onset * 0.1);
    }
    double a = 0, b = 0;
    for (int t = 0; t < steps; ++t) {
      a = 0.5 * a + 0.87 * normal(rng);
      b = 0.5 * b + 0.87 * normal(rng);
      const bool bad = anomalous && t >= onset;
      v1::EpisodeStep& step = ep.steps.emplace_back();
      step.mutable_observation()->set_t(t * 0.1);
      auto& numeric =
          *step.mutable_observation()->mutable_generic()->mutable_numeric();
      numeric["a"] = bad ? a + 4 : a;
      numeric["b"] = b;
      step.set_label(bad ? "ANOMALY" : "SAFE");
    }
    d.episodes.push_back(std::move(ep));
  }
  return d;
}

std::vector<int> All(const Dataset& d) {
  std::vector<int> all;
  for (size_t i = 0; i < d.episodes.size(); ++i) all.push_back(i);
  return all;
}

// The detector's score at every step of `episode`.
std::vector<double> Scores(const NominalDetector& detector,
                           const v1::ModelBundle& bundle,
                           const Episode& episode) {
  auto encoder = FeatureEncoder::Create(bundle.schema());
  EXPECT_TRUE(encoder.ok()) << encoder.status();
  auto x = EncodeEpisode(**encoder, episode);
  EXPECT_TRUE(x.ok()) << x.status();
  std::vector<double> out;
  auto state = detector.NewState();
  for (long t = 0; t < x->rows(); ++t) {
    const auto& obs = episode.steps[t].observation();
    const int action =
        obs.has_manipulation()
            ? static_cast<int>(obs.manipulation().action().type())
            : 0;
    out.push_back(state->Step(x->row(t).data(), action));
  }
  return out;
}

class PlantedTest : public ::testing::Test {
 protected:
  void SetUp() override {
    train_ = Planted(20, 0, 1);
    auto b = TrainDetector(train_, All(train_), options_);
    ASSERT_TRUE(b.ok()) << b.status();
    bundle_ = *b;
    auto d = NominalDetector::Load(bundle_);
    ASSERT_TRUE(d.ok()) << d.status();
    detector_ = *std::move(d);
  }
  DetectorTrainOptions options_;
  Dataset train_;
  v1::ModelBundle bundle_;
  std::unique_ptr<NominalDetector> detector_;
};

TEST_F(PlantedTest, BundleIsADetectorWithTheDataSetsClassesAndSchema) {
  EXPECT_EQ(bundle_.engine(), kDetectorBundleName);
  ASSERT_EQ(bundle_.classes_size(), 2);
  EXPECT_EQ(bundle_.classes(0), "SAFE");
  // generic/v2 of two columns: per column its value, first difference and
  // five statistics over each of the two default windows; then the time.
  EXPECT_EQ(bundle_.schema().encoder(), "generic/v2");
  EXPECT_EQ(bundle_.schema().features_size(), 2 * (2 + 5 * 2) + 1);
  EXPECT_TRUE(model::ValidateBundle(bundle_).ok());
  EXPECT_EQ(detector_->num_features(), 2 * (2 + 5 * 2) + 1);
  EXPECT_EQ(detector_->window(), options_.window);
  EXPECT_EQ(bundle_.provenance().train_episodes(), 20u);
}

TEST_F(PlantedTest, FiresOnTheAnomalyAndRarelyOnNominalSteps) {
  const Dataset test = Planted(10, 10, 2);
  long nominal = 0, nominal_fired = 0, anomalous = 0, anomalous_fired = 0;
  for (const Episode& e : test.episodes) {
    const std::vector<double> s = Scores(*detector_, bundle_, e);
    for (size_t t = 0; t < s.size(); ++t) {
      if (e.steps[t].label() == "SAFE") {
        ++nominal;
        nominal_fired += s[t] > 0;
      } else if (static_cast<int>(t) >= e.info.onset_step() + options_.window) {
        ++anomalous;
        anomalous_fired += s[t] > 0;
      }
    }
  }
  EXPECT_GT(anomalous_fired, 0.95 * anomalous);
  EXPECT_LT(nominal_fired, 0.05 * nominal);
}

// The fraction of the steps of `data` on which `bundle`'s detector fires.
double FiringRate(const v1::ModelBundle& bundle, const Dataset& data) {
  auto detector = NominalDetector::Load(bundle);
  EXPECT_TRUE(detector.ok()) << detector.status();
  long steps = 0, fired = 0;
  for (const Episode& e : data.episodes) {
    for (double s : Scores(**detector, bundle, e)) {
      ++steps;
      fired += s > 0;
    }
  }
  return static_cast<double>(fired) / steps;
}

TEST_F(PlantedTest, CalibrationMeetsTheFalseAlarmRateOnTrainingData) {
  const double steps = 20 * 120;
  for (double target : {0.001, 0.05}) {
    // In-sample: the final model's own training steps; the per-step
    // quantiles alone (no bound on the runs that fire).
    DetectorTrainOptions o;
    o.false_alarm_rate = target;
    o.run_false_alarm_rate = 0;
    o.calibration_folds = 0;
    auto b = TrainDetector(train_, All(train_), o);
    ASSERT_TRUE(b.ok()) << b.status();
    const double rate = FiringRate(*b, train_);
    EXPECT_LE(rate, target);
    EXPECT_GE(rate, target - 5 / steps);
    EXPECT_DOUBLE_EQ(b->provenance().metrics().at("train_false_alarm_rate"),
                     rate);
    // Cross-fitted: the held-out scores meet the target, and the final
    // model, which saw every step, fires no more often on them.
    o.calibration_folds = 5;
    b = TrainDetector(train_, All(train_), o);
    ASSERT_TRUE(b.ok()) << b.status();
    const double held_out =
        b->provenance().metrics().at("calibration_false_alarm_rate");
    EXPECT_LE(held_out, target);
    EXPECT_GE(held_out, target - 5 / steps);
    EXPECT_LE(FiringRate(*b, train_), target + 5 / steps);
  }
}

TEST_F(PlantedTest, HigherFalseAlarmRateFiresMoreOftenOnNewEpisodes) {
  const Dataset fresh = Planted(10, 0, 5);
  DetectorTrainOptions loose = options_;
  loose.false_alarm_rate = 0.2;
  loose.run_false_alarm_rate = 0;
  auto b = TrainDetector(train_, All(train_), loose);
  ASSERT_TRUE(b.ok()) << b.status();
  const double rate = FiringRate(*b, fresh);
  EXPECT_GT(rate, 0.1);
  EXPECT_LT(rate, 0.3);
  EXPECT_LT(FiringRate(bundle_, fresh), 0.02);
}

TEST_F(PlantedTest, RoundTripThroughBundleBytesGivesIdenticalScores) {
  auto bytes = model::EncodeBundle(bundle_);
  ASSERT_TRUE(bytes.ok()) << bytes.status();
  auto decoded = model::DecodeBundle(*bytes, "detector.pb");
  ASSERT_TRUE(decoded.ok()) << decoded.status();
  auto again = NominalDetector::Load(*decoded);
  ASSERT_TRUE(again.ok()) << again.status();
  const Dataset test = Planted(1, 1, 3);
  for (const Episode& e : test.episodes) {
    EXPECT_EQ(Scores(*detector_, bundle_, e), Scores(**again, *decoded, e));
  }
}

TEST_F(PlantedTest, RefusesABadTensorNamingIt) {
  v1::ModelBundle bad = bundle_;
  (*bad.mutable_parameters())["variance"].set_values(0, -1);
  auto d = NominalDetector::Load(bad);
  ASSERT_FALSE(d.ok());
  EXPECT_EQ(d.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(d.status().message().find("variance"), std::string::npos)
      << d.status();

  bad = bundle_;
  bad.mutable_parameters()->erase("transition");
  d = NominalDetector::Load(bad);
  ASSERT_FALSE(d.ok());
  EXPECT_NE(d.status().message().find("\"transition\""), std::string::npos)
      << d.status();

  bad = bundle_;
  (*bad.mutable_parameters())["mean"].add_values(0);
  d = NominalDetector::Load(bad);
  ASSERT_FALSE(d.ok());
  EXPECT_NE(d.status().message().find("\"mean\""), std::string::npos)
      << d.status();

  bad = bundle_;
  (*bad.mutable_hyperparameters())["window"] = 0;
  d = NominalDetector::Load(bad);
  ASSERT_FALSE(d.ok());
  EXPECT_NE(d.status().message().find("window"), std::string::npos);

  bad = bundle_;
  bad.mutable_hyperparameters()->erase("threshold.3");
  d = NominalDetector::Load(bad);
  ASSERT_FALSE(d.ok());
  EXPECT_NE(d.status().message().find("threshold.3"), std::string::npos);

  bad = bundle_;
  bad.set_engine("hmm");
  EXPECT_FALSE(NominalDetector::Load(bad).ok());
}

TEST(TrainDetectorTest, RefusesBadOptionsAndIndices) {
  const Dataset d = Planted(2, 0, 1);
  DetectorTrainOptions o;
  o.false_alarm_rate = 1;
  auto b = TrainDetector(d, All(d), o);
  ASSERT_FALSE(b.ok());
  EXPECT_NE(b.status().message().find("false_alarm_rate"), std::string::npos);
  o = {};
  o.states = 5;
  EXPECT_FALSE(TrainDetector(d, All(d), o).ok());
  o = {};
  o.window = 0;
  EXPECT_FALSE(TrainDetector(d, All(d), o).ok());
  EXPECT_FALSE(TrainDetector(d, {0, 0}, {}).ok());
  EXPECT_FALSE(TrainDetector(d, {5}, {}).ok());
  EXPECT_FALSE(TrainDetector(d, {}, {}).ok());
}

TEST(TrainDetectorTest, RefusesDataWithoutSafeSteps) {
  Dataset d = Planted(0, 2, 1);
  for (Episode& e : d.episodes) {
    for (auto& s : e.steps) s.set_label("ANOMALY");
  }
  auto b = TrainDetector(d, All(d), {});
  ASSERT_FALSE(b.ok());
  EXPECT_NE(b.status().message().find("SAFE"), std::string::npos);
}

}  // namespace
}  // namespace wentwrong::detect
