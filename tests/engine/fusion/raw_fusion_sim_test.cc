// The raw path against the fused path on simulated episodes: the sim's raw
// streams (sim/raw_streams.h) fused by RawFusion, compared field by field
// with the episode's own fused observations. docs/fusion.md quotes the
// figures this test prints.
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <mutex>
#include <string>
#include <vector>

#include "engine/features/encoder.h"
#include "engine/fusion/raw_fusion.h"
#include "engine/model/loader.h"
#include "gtest/gtest.h"
#include "sim/raw_streams.h"
#include "sim/simulator.h"

namespace wentwrong::fusion {
namespace {

struct Agreement {
  int steps = 0;
  int gripper = 0;
  int force = 0;   // within 3 units of 0..100
  int finger = 0;  // within 2 units
  int laser = 0;   // within 1 cm
  int beliefs = 0;
  int existence = 0;
  int on = 0;
  int missing_objects = 0;  // fused beliefs the raw path lacks
  double position_error_m = 0.0;
  int positions = 0;
  int confusion[4][4] = {};  // existence: fused x raw
  void Add(const Agreement& o) {
    for (int i = 0; i < 4; ++i) {
      for (int j = 0; j < 4; ++j) confusion[i][j] += o.confusion[i][j];
    }
    steps += o.steps;
    gripper += o.gripper;
    force += o.force;
    finger += o.finger;
    laser += o.laser;
    beliefs += o.beliefs;
    existence += o.existence;
    on += o.on;
    missing_objects += o.missing_objects;
    position_error_m += o.position_error_m;
    positions += o.positions;
  }
};

Agreement Compare(const sim::SimulatedEpisode& e,
                  const std::vector<v1::Observation>& raw) {
  Agreement a;
  const size_t n = std::min(e.episode.steps.size(), raw.size());
  for (size_t k = 0; k < n; ++k) {
    const v1::ManipulationObservation& f =
        e.episode.steps[k].observation().manipulation();
    const v1::ManipulationObservation& r = raw[k].manipulation();
    ++a.steps;
    a.gripper += f.gripper() == r.gripper();
    a.force += std::abs(f.gripper_force() - r.gripper_force()) <= 3.0;
    a.finger += std::abs(f.finger_position() - r.finger_position()) <= 2.0;
    a.laser += std::abs(f.laser_distance_m() - r.laser_distance_m()) <= 0.01;
    std::map<std::string, const v1::ObjectBelief*> by_id;
    for (const v1::ObjectBelief& b : r.objects()) by_id[b.id()] = &b;
    for (const v1::ObjectBelief& b : f.objects()) {
      ++a.beliefs;
      auto it = by_id.find(b.id());
      if (it == by_id.end()) {
        ++a.missing_objects;
        a.existence += b.existence() == v1::EXISTENCE_NO;
        a.on += b.on().empty();
        ++a.confusion[b.existence()][0];
        continue;
      }
      const v1::ObjectBelief& c = *it->second;
      a.existence += b.existence() == c.existence();
      ++a.confusion[b.existence()][c.existence()];
      a.on += b.on() == c.on();
      if (b.existence() == v1::EXISTENCE_YES &&
          c.existence() == v1::EXISTENCE_YES) {
        a.position_error_m += std::hypot(b.position().x() - c.position().x(),
                                         b.position().y() - c.position().y(),
                                         b.position().z() - c.position().z());
        ++a.positions;
      }
    }
  }
  return a;
}

std::vector<v1::Observation> FuseRaw(const sim::SimulatedEpisode& e,
                                     RawFusionStats* stats) {
  const std::vector<v1::RawSample> samples =
      sim::MakeRawStreams(e.raw_truth, sim::RawStreamOptions(), e.seed);
  RawFusion fusion(RawFusionOptions(), nullptr);
  std::vector<v1::Observation> ticks;
  for (const v1::RawSample& s : samples) {
    const std::optional<RawRefusal> refusal = fusion.Add(s, &ticks);
    EXPECT_FALSE(refusal) << refusal->field << ": " << refusal->message;
  }
  fusion.Flush(&ticks);
  *stats = fusion.stats();
  return ticks;
}

// A few episodes of every cause; WENTWRONG_RAW_AGREEMENT_FULL=1 runs the
// paper's 120 and 10 safe ones per scenario (docs/fusion.md's figures).
sim::SimulationPlan Plan() {
  sim::SimulationPlan plan;
  const char* full = std::getenv("WENTWRONG_RAW_AGREEMENT_FULL");
  if (full != nullptr && std::string(full) == "1") {
    plan.safe_per_scenario = 10;
  } else {
    plan.dis = 2;
    plan.loc = 2;
    plan.tower = 2;
    plan.unb_fraction = 0.5;
  }
  return plan;
}

TEST(RawFusionSimTest, RawPathAgreesWithFusedObservations) {
  const sim::SimulationPlan plan = Plan();
  std::mutex mu;
  Agreement total;
  int episodes = 0;
  int tick_count_matches = 0;
  uint64_t late = 0;
  auto data = sim::SimulateDataset(
      plan, sim::SimulatorOptions(), 3,
      [&](const sim::SimulatedEpisode& e) -> absl::Status {
        RawFusionStats stats;
        const std::vector<v1::Observation> raw = FuseRaw(e, &stats);
        const Agreement a = Compare(e, raw);
        std::lock_guard<std::mutex> lock(mu);
        total.Add(a);
        ++episodes;
        // The streams span [0, steps * 0.1 s): the last half window is one
        // tick more.
        tick_count_matches += raw.size() == e.episode.steps.size() ||
                              raw.size() == e.episode.steps.size() + 1;
        for (int s = 0; s < kNumRawSensors; ++s) late += stats.late[s];
        return absl::OkStatus();
      });
  ASSERT_TRUE(data.ok()) << data.status();
  ASSERT_GT(episodes, 0);
  const auto pct = [](int x, int n) { return n > 0 ? 100.0 * x / n : 0.0; };
  std::printf(
      "raw vs fused, %d episodes, %d steps, %d beliefs:\n"
      "  ticks = steps in %d episodes; late samples %llu\n"
      "  gripper state %.2f%%, force within 3 %.2f%%, finger within 2 "
      "%.2f%%, laser within 1 cm %.2f%%\n"
      "  existence %.2f%%, on %.2f%%, beliefs missing %d, mean position "
      "error %.2f mm over %d\n",
      episodes, total.steps, total.beliefs, tick_count_matches,
      static_cast<unsigned long long>(late), pct(total.gripper, total.steps),
      pct(total.force, total.steps), pct(total.finger, total.steps),
      pct(total.laser, total.steps), pct(total.existence, total.beliefs),
      pct(total.on, total.beliefs), total.missing_objects,
      total.positions > 0 ? 1000.0 * total.position_error_m / total.positions
                          : 0.0,
      total.positions);
  std::printf("  existence, fused (rows) x raw (none, yes, no, unknown):\n");
  const char* names[] = {"none", "yes", "no", "unknown"};
  for (int i = 1; i < 4; ++i) {
    std::printf("    %-8s %7d %7d %7d %7d\n", names[i], total.confusion[i][0],
                total.confusion[i][1], total.confusion[i][2],
                total.confusion[i][3]);
  }
  EXPECT_EQ(tick_count_matches, episodes);
  EXPECT_EQ(late, 0u);
  EXPECT_GE(pct(total.gripper, total.steps), 95.0);
  EXPECT_GE(pct(total.force, total.steps), 95.0);
  EXPECT_GE(pct(total.existence, total.beliefs), 95.0);
  EXPECT_GE(pct(total.on, total.beliefs), 95.0);
}

// The shipped models label the raw path's episodes as they label the fused
// ones. The sound and the action are the fused episode's (the sound
// classifier and the plan are not this test's), so what differs is the
// fusion of the gripper, laser and vision.
TEST(RawFusionSimTest, ShippedModelsLabelTheRawPathAsTheFusedOne) {
  const char* root = std::getenv("WENTWRONG_SOURCE_DIR");
  ASSERT_NE(root, nullptr);
  auto models =
      model::LoadModelSet(std::filesystem::path(root) / "models", "default");
  ASSERT_TRUE(models.ok()) << models.status();
  auto encoder = FeatureEncoder::Create(models->schema);
  ASSERT_TRUE(encoder.ok()) << encoder.status();
  std::mutex mu;
  std::map<std::string, int> same_verdict;
  std::map<std::string, int> same_steps;
  int episodes = 0;
  int steps = 0;
  auto data = sim::SimulateDataset(
      Plan(), sim::SimulatorOptions(), 3,
      [&](const sim::SimulatedEpisode& e) -> absl::Status {
        RawFusionStats stats;
        const std::vector<v1::Observation> ticks = FuseRaw(e, &stats);
        Episode raw;
        raw.info = e.episode.info;
        for (size_t k = 0; k < e.episode.steps.size() && k < ticks.size();
             ++k) {
          v1::EpisodeStep& step = raw.steps.emplace_back(e.episode.steps[k]);
          const v1::ManipulationObservation& fused =
              step.observation().manipulation();
          v1::Observation o = ticks[k];
          *o.mutable_manipulation()->mutable_action() = fused.action();
          o.mutable_manipulation()->set_sound(fused.sound());
          *step.mutable_observation() = o;
        }
        auto xf = EncodeEpisode(**encoder, e.episode);
        auto xr = EncodeEpisode(**encoder, raw);
        if (!xf.ok()) return xf.status();
        if (!xr.ok()) return xr.status();
        std::map<std::string, std::pair<int, int>> counts;
        for (const auto& engine : models->engines) {
          auto lf = engine->Label(*xf);
          auto lr = engine->Label(*xr);
          if (!lf.ok()) return lf.status();
          if (!lr.ok()) return lr.status();
          int same = 0;
          for (size_t i = 0; i < lf->labels.size(); ++i) {
            same += lf->labels[i] == lr->labels[i];
          }
          counts[engine->name()] = {lf->labels.back() == lr->labels.back(),
                                    same};
        }
        std::lock_guard<std::mutex> lock(mu);
        ++episodes;
        steps += static_cast<int>(raw.steps.size());
        for (const auto& [name, c] : counts) {
          same_verdict[name] += c.first;
          same_steps[name] += c.second;
        }
        return absl::OkStatus();
      });
  ASSERT_TRUE(data.ok()) << data.status();
  ASSERT_GT(episodes, 0);
  std::printf("labels of the raw path = fused path, %d episodes, %d steps:\n",
              episodes, steps);
  for (const auto& [name, same] : same_verdict) {
    const double episode_pct = 100.0 * same / episodes;
    std::printf("  %-10s last step %.1f%% of episodes, every step %.1f%%\n",
                name.c_str(), episode_pct, 100.0 * same_steps[name] / steps);
    // At most one episode in six may end on another label: the tuned AROW
    // CRF of the shipped set (make models, --tune) ends one of the six on
    // another label (every step: 87.5% alike), where the untuned one
    // ended none; the inner folds that tune it see fused episodes only.
    EXPECT_GE(episode_pct, 80.0) << name;
  }
}

}  // namespace
}  // namespace wentwrong::fusion
