// Evidence on simulated episodes: for each cause, Explain at the true onset
// names what the simulator did.
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "engine/evidence/evidence.h"
#include "gtest/gtest.h"
#include "sim/random.h"
#include "sim/scenario.h"
#include "sim/simulator.h"

namespace wentwrong::evidence {
namespace {

struct Case {
  sim::Scenario scenario;
  sim::Cause cause;
};

// Episodes of `cause` over the scenarios that have it.
std::vector<sim::SimulatedEpisode> Simulate(sim::Cause cause, int per_scenario,
                                            uint64_t seed) {
  const sim::SimulatorOptions options;
  std::vector<sim::Scenario> scenarios = {
      sim::Scenario::kPush, sim::Scenario::kPick, sim::Scenario::kTower};
  if (cause == sim::Cause::kUnb) scenarios = {sim::Scenario::kTower};
  std::vector<sim::SimulatedEpisode> out;
  uint64_t stream = 0;
  for (sim::Scenario scenario : scenarios) {
    for (int i = 0; i < per_scenario; ++i) {
      sim::Rng rng(sim::MixSeed(seed, ++stream));
      absl::StatusOr<sim::EpisodeSpec> spec =
          sim::SampleEpisode(scenario, cause, false, options.world,
                             options.intervention, options.tower, rng);
      EXPECT_TRUE(spec.ok()) << spec.status();
      if (!spec.ok()) continue;
      absl::StatusOr<sim::SimulatedEpisode> e = sim::SimulateEpisode(
          *spec, options, sim::MixSeed(seed, 1000 + stream),
          absl::StrCat("e", stream));
      EXPECT_TRUE(e.ok()) << e.status();
      if (e.ok()) out.push_back(*std::move(e));
    }
  }
  return out;
}

std::vector<v1::Evidence> ExplainAtOnset(const sim::SimulatedEpisode& e) {
  v1::FeatureSchema schema;
  schema.set_encoder("manipulation/v1");
  EvidenceRecorder recorder(schema, {"SAFE", "LOC", "DIS", "UNB"});
  for (size_t i = 0; i < e.episode.steps.size(); ++i) {
    const v1::Observation& o = e.episode.steps[i].observation();
    recorder.Observe(static_cast<uint32_t>(i), o, nullptr,
                     o.manipulation().action());
  }
  return recorder.Explain(e.episode.info.cause(), e.episode.info.onset_step());
}

// Whether `items` name what the simulator did: DIS: the object taken
// vanishing or moving; LOC: the object moved; UNB: the placement whose
// offset made the tower fall, at its release step.
bool NamesTheCause(const sim::SimulatedEpisode& e,
                   const std::vector<v1::Evidence>& items) {
  const std::string& cause = e.episode.info.cause();
  for (const v1::Evidence& it : items) {
    if (cause == "UNB" && it.kind() == v1::Evidence::KIND_PLACEMENT &&
        static_cast<int>(it.step()) == e.episode.info.cause_step()) {
      return true;
    }
    if (cause == "DIS" && it.object() == e.intervened_object &&
        (it.kind() == v1::Evidence::KIND_EXISTENCE ||
         it.kind() == v1::Evidence::KIND_DISPLACEMENT)) {
      return true;
    }
    if (cause == "LOC" && it.object() == e.intervened_object &&
        it.kind() == v1::Evidence::KIND_DISPLACEMENT) {
      return true;
    }
  }
  return false;
}

class EvidenceSimTest : public ::testing::TestWithParam<sim::Cause> {};

// Nearly every episode (vision misses and occlusions may hide the one
// symptom now and then): at least 5 of 6 per scenario.
TEST_P(EvidenceSimTest, ExplainNamesTheCauseNearItsOnset) {
  const std::vector<sim::SimulatedEpisode> episodes =
      Simulate(GetParam(), 6, 11);
  ASSERT_FALSE(episodes.empty());
  int named = 0;
  std::string misses;
  for (const sim::SimulatedEpisode& e : episodes) {
    const std::vector<v1::Evidence> items = ExplainAtOnset(e);
    EXPECT_LE(items.size(), EvidenceOptions().max_items);
    const double onset_t = e.episode.info.onset_t();
    for (const v1::Evidence& it : items) {
      // Near the onset, but for UNB's placement long before it.
      if (it.kind() == v1::Evidence::KIND_PLACEMENT) continue;
      EXPECT_GE(it.t(), onset_t - EvidenceOptions().window_before_s);
      EXPECT_LE(it.t(), onset_t + EvidenceOptions().window_after_s);
    }
    if (NamesTheCause(e, items)) {
      ++named;
    } else {
      misses += "\n" + e.episode.info.note() + ":";
      for (const v1::Evidence& it : items) misses += "\n  " + it.text();
    }
  }
  const int allowed_misses = static_cast<int>(episodes.size()) / 6;
  EXPECT_GE(named, static_cast<int>(episodes.size()) - allowed_misses)
      << misses;
}

INSTANTIATE_TEST_SUITE_P(Causes, EvidenceSimTest,
                         ::testing::Values(sim::Cause::kDis, sim::Cause::kLoc,
                                           sim::Cause::kUnb),
                         [](const ::testing::TestParamInfo<sim::Cause>& info) {
                           return std::string(sim::CauseName(info.param));
                         });

}  // namespace
}  // namespace wentwrong::evidence
