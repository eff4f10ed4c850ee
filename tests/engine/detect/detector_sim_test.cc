// The detector on simulated manipulation episodes: it joins a model set
// beside the engines and fires after the onset of most anomalies.
#include <unistd.h>

#include <filesystem>
#include <numeric>

#include "engine/detect/detector.h"
#include "engine/detect/expectations.h"
#include "engine/features/encoder.h"
#include "engine/model/model_set.h"
#include "engine/train/train.h"
#include "gtest/gtest.h"
#include "sim/simulator.h"

namespace wentwrong::detect {
namespace {

Dataset Simulate(uint64_t seed, int safe) {
  sim::SimulationPlan plan;
  plan.dis = 6;
  plan.loc = 6;
  plan.tower = 6;
  plan.unb_fraction = 0.5;
  plan.safe_per_scenario = safe;
  auto d = sim::SimulateDataset(plan, sim::SimulatorOptions(), seed);
  EXPECT_TRUE(d.ok()) << d.status();
  return *std::move(d);
}

std::vector<int> All(const Dataset& d) {
  std::vector<int> all(d.episodes.size());
  std::iota(all.begin(), all.end(), 0);
  return all;
}

// The first step whose score is > 0, or -1.
int FirstDetection(const NominalDetector& detector,
                   const FeatureEncoder& encoder, const Episode& episode) {
  auto x = EncodeEpisode(encoder, episode);
  EXPECT_TRUE(x.ok()) << x.status();
  auto state = detector.NewState();
  for (long t = 0; t < x->rows(); ++t) {
    const int action =
        episode.steps[t].observation().manipulation().action().type();
    if (state->Step(x->row(t).data(), action) > 0) return static_cast<int>(t);
  }
  return -1;
}

class SimulatedTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    train_ = new Dataset(Simulate(7, 2));
    test_ = new Dataset(Simulate(8, 2));
  }
  static void TearDownTestSuite() {
    delete train_;
    delete test_;
  }
  static const Dataset* train_;
  static const Dataset* test_;
};
const Dataset* SimulatedTest::train_ = nullptr;
const Dataset* SimulatedTest::test_ = nullptr;

TEST_F(SimulatedTest, JoinsAModelSetBesideAnEngine) {
  auto engine = train::TrainEngine(*train_, All(*train_), "hmm", {});
  ASSERT_TRUE(engine.ok()) << engine.status();
  auto detector = TrainDetector(*train_, All(*train_), {});
  ASSERT_TRUE(detector.ok()) << detector.status();
  EXPECT_EQ(detector->schema().SerializeAsString(),
            engine->bundle.schema().SerializeAsString());
  const auto root = std::filesystem::temp_directory_path() /
                    ("detector_sim_test." + std::to_string(::getpid()));
  auto writer = model::VersionWriter::Begin(root, "default");
  ASSERT_TRUE(writer.ok()) << writer.status();
  EXPECT_TRUE(writer->Add(engine->bundle).ok());
  EXPECT_TRUE(writer->Add(*detector).ok());
  EXPECT_TRUE(writer->Commit().ok());
  std::filesystem::remove_all(root);
}

TEST_F(SimulatedTest, FiresAfterTheOnsetOfMostAnomalies) {
  auto bundle = TrainDetector(*train_, All(*train_), {});
  ASSERT_TRUE(bundle.ok()) << bundle.status();
  auto detector = NominalDetector::Load(*bundle);
  ASSERT_TRUE(detector.ok()) << detector.status();
  auto encoder = FeatureEncoder::Create(bundle->schema());
  ASSERT_TRUE(encoder.ok());
  int anomalous = 0, after_onset = 0, safe = 0, safe_fired = 0;
  for (const Episode& e : test_->episodes) {
    const int first = FirstDetection(**detector, **encoder, e);
    if (!e.info.has_onset_step()) {
      ++safe;
      safe_fired += first >= 0;
      continue;
    }
    ++anomalous;
    after_onset += first >= e.info.onset_step();
  }
  // Trained on 27 episodes only: the thresholds are rough, so false alarms
  // on safe episodes are not measured here (docs/detection.md has them).
  EXPECT_GE(after_onset, 0.7 * anomalous);
  EXPECT_EQ(safe, 9);
}

// The expectation rules: silent on every SAFE step, and they catch most
// anomalies after their onset.
TEST_F(SimulatedTest, RulesHoldOnSafeStepsAndCatchMostAnomalies) {
  int anomalous = 0, caught = 0;
  for (const Dataset* d : {train_, test_}) {
    for (const Episode& e : d->episodes) {
      ExpectationMonitor monitor;
      bool fired = false;
      for (size_t t = 0; t < e.steps.size(); ++t) {
        const v1::Observation& o = e.steps[t].observation();
        auto v = monitor.Step(static_cast<uint32_t>(t), o.manipulation(), o.t(),
                              o.manipulation().action());
        if (!v.has_value()) continue;
        EXPECT_NE(e.steps[t].label(), "SAFE")
            << e.info.id() << " step " << t << ": " << v->reason;
        fired = true;
      }
      if (e.info.has_onset_step()) {
        ++anomalous;
        caught += fired;
      }
    }
  }
  EXPECT_GE(caught, 0.6 * anomalous);
}

}  // namespace
}  // namespace wentwrong::detect
