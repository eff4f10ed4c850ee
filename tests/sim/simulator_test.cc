#include "sim/simulator.h"

#include <map>
#include <set>
#include <string>

#include "engine/data/dataset.h"
#include "google/protobuf/util/message_differencer.h"
#include "gtest/gtest.h"
#include "tests/sim/episode_helpers.h"

namespace wentwrong::sim {
namespace {

using ::google::protobuf::util::MessageDifferencer;

// A handful of episodes of every kind.
SimulationPlan Small() {
  SimulationPlan plan;
  plan.dis = 3;
  plan.loc = 3;
  plan.tower = 4;
  plan.unb_fraction = 0.5;
  plan.safe_per_scenario = 1;
  return plan;
}

bool SameData(const Dataset& a, const Dataset& b) {
  if (!MessageDifferencer::Equals(a.info, b.info)) return false;
  if (a.episodes.size() != b.episodes.size()) return false;
  for (size_t i = 0; i < a.episodes.size(); ++i) {
    const Episode& x = a.episodes[i];
    const Episode& y = b.episodes[i];
    if (!MessageDifferencer::Equals(x.info, y.info)) return false;
    if (x.steps.size() != y.steps.size()) return false;
    for (size_t t = 0; t < x.steps.size(); ++t) {
      if (!MessageDifferencer::Equals(x.steps[t], y.steps[t])) return false;
    }
  }
  return true;
}

class SmallSetTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    auto d = SimulateDataset(Small(), SimulatorOptions(), 7);
    ASSERT_TRUE(d.ok()) << d.status();
    data_ = new Dataset(*std::move(d));
  }
  static void TearDownTestSuite() { delete data_; }
  static const Dataset* data_;
};
const Dataset* SmallSetTest::data_ = nullptr;

TEST_F(SmallSetTest, SameSeedSameDataAnyThreadCount) {
  SimulatorOptions two;
  two.threads = 2;
  auto again = SimulateDataset(Small(), two, 7);
  ASSERT_TRUE(again.ok()) << again.status();
  EXPECT_TRUE(SameData(*data_, *again));
}

TEST_F(SmallSetTest, DifferentSeedDifferentData) {
  auto other = SimulateDataset(Small(), SimulatorOptions(), 8);
  ASSERT_TRUE(other.ok()) << other.status();
  EXPECT_FALSE(SameData(*data_, *other));
}

TEST_F(SmallSetTest, InfoNamesTheFourClasses) {
  const v1::DatasetInfo& info = data_->info;
  EXPECT_EQ(
      std::vector<std::string>(info.classes().begin(), info.classes().end()),
      (std::vector<std::string>{"SAFE", "LOC", "DIS", "UNB"}));
  EXPECT_EQ(info.observation_kind(), "manipulation");
  EXPECT_EQ(data_->episodes.size(), 3u + 3u + 4u + 3u);
}

TEST_F(SmallSetTest, EveryEpisodeValidates) {
  for (const Episode& e : data_->episodes) {
    EXPECT_TRUE(ValidateEpisode(data_->info, e, e.info.id()).ok())
        << ValidateEpisode(data_->info, e, e.info.id());
  }
}

TEST_F(SmallSetTest, SafeBeforeTheOnsetAndTheCauseAfter) {
  for (const Episode& e : data_->episodes) {
    const v1::EpisodeInfo& info = e.info;
    EXPECT_EQ(info.steps(), e.steps.size());
    if (info.cause() == "SAFE") {
      EXPECT_FALSE(info.has_onset_step()) << info.id();
      for (const v1::EpisodeStep& s : e.steps) EXPECT_EQ(s.label(), "SAFE");
      continue;
    }
    ASSERT_TRUE(info.has_onset_step()) << info.id();
    const int onset = info.onset_step();
    ASSERT_GT(onset, 0);
    ASSERT_LT(onset, static_cast<int>(e.steps.size()));
    EXPECT_DOUBLE_EQ(info.onset_t(), e.steps[onset].observation().t());
    for (int t = 0; t < static_cast<int>(e.steps.size()); ++t) {
      EXPECT_EQ(e.steps[t].label(), t < onset ? "SAFE" : info.cause())
          << info.id() << " step " << t;
    }
    // The robot notices and stops within seconds, not at once.
    const int after = static_cast<int>(e.steps.size()) - onset;
    EXPECT_GE(after, 10) << info.id();
    EXPECT_LE(after, 250) << info.id();
  }
}

TEST_F(SmallSetTest, UnbalancedTowersNameAnEarlierPlacement) {
  int unb = 0;
  for (const Episode& e : data_->episodes) {
    if (e.info.cause() != "UNB") {
      EXPECT_FALSE(e.info.has_cause_step()) << e.info.id();
      continue;
    }
    ++unb;
    EXPECT_EQ(e.info.scenario(), "tower");
    ASSERT_TRUE(e.info.has_cause_step());
    EXPECT_LT(e.info.cause_step(), e.info.onset_step());
    // The cause step is a release during a put-down-on.
    const v1::ActionState& a =
        e.steps[e.info.cause_step()].observation().manipulation().action();
    EXPECT_EQ(a.type(), v1::ACTION_TYPE_PUT_DOWN_ON);
    EXPECT_EQ(a.phase(), 4u);
  }
  EXPECT_EQ(unb, 2);
}

TEST_F(SmallSetTest, EveryStepListsEveryObjectWithStableIds) {
  for (const Episode& e : data_->episodes) {
    const auto& first = e.steps.front().observation().manipulation();
    EXPECT_GE(first.objects_size(), 5);
    for (const v1::EpisodeStep& s : e.steps) {
      const auto& m = s.observation().manipulation();
      ASSERT_EQ(m.objects_size(), first.objects_size());
      for (int i = 0; i < m.objects_size(); ++i) {
        EXPECT_EQ(m.objects(i).id(), first.objects(i).id());
        EXPECT_EQ(m.objects(i).type(), first.objects(i).type());
        EXPECT_NE(m.objects(i).existence(), v1::EXISTENCE_UNSPECIFIED);
      }
      EXPECT_NE(m.sound(), v1::SOUND_CLASS_UNSPECIFIED);
      EXPECT_NE(m.gripper(), v1::GRIPPER_STATE_UNSPECIFIED);
      if (m.action().type() != v1::ACTION_TYPE_UNSPECIFIED) {
        EXPECT_GE(m.action().phase(), 1u);
        EXPECT_LE(m.action().phase(),
                  static_cast<uint32_t>(PhaseCount(m.action().type())));
      }
    }
  }
}

TEST(SimulateDatasetTest, DefaultSetMirrorsThePaper) {
  SimulatorOptions options;
  options.threads = 2;
  auto d = SimulateDataset(SimulationPlan(), options, 1);
  ASSERT_TRUE(d.ok()) << d.status();
  ASSERT_EQ(d->episodes.size(), 120u);
  std::map<std::string, int> causes;
  std::map<std::string, std::set<std::string>> scenarios;
  int towers = 0;
  size_t steps = 0;
  for (const Episode& e : d->episodes) {
    ++causes[e.info.cause()];
    scenarios[e.info.cause()].insert(e.info.scenario());
    towers += e.info.scenario() == "tower" &&
              (e.info.cause() == "UNB" || e.info.cause() == "SAFE");
    steps += e.steps.size();
    EXPECT_GE(e.steps.size(), 60u) << e.info.id();
    EXPECT_LE(e.steps.size(), 450u) << e.info.id();
  }
  EXPECT_EQ(causes["DIS"], 49);
  EXPECT_EQ(causes["LOC"], 32);
  EXPECT_EQ(causes["UNB"], 26);
  EXPECT_EQ(causes["SAFE"], 13);
  EXPECT_EQ(towers, 39);
  const std::set<std::string> all = {"push", "pick", "tower"};
  EXPECT_EQ(scenarios["DIS"], all);
  EXPECT_EQ(scenarios["LOC"], all);
  // Episodes of 10-40 s, a few thousand steps per cause.
  const double mean = static_cast<double>(steps) / d->episodes.size();
  EXPECT_GT(mean, 150.0);
  EXPECT_LT(mean, 350.0);
}

TEST(SimulateDatasetTest, SafeOptionAddsSafeEpisodesOfEveryScenario) {
  SimulationPlan plan;
  plan.dis = plan.loc = plan.tower = 0;
  plan.safe_per_scenario = 2;
  auto d = SimulateDataset(plan, SimulatorOptions(), 3);
  ASSERT_TRUE(d.ok()) << d.status();
  std::map<std::string, int> scenarios;
  for (const Episode& e : d->episodes) {
    EXPECT_EQ(e.info.cause(), "SAFE");
    ++scenarios[e.info.scenario()];
  }
  EXPECT_EQ(scenarios, (std::map<std::string, int>{
                           {"pick", 2}, {"push", 2}, {"tower", 2}}));
}

TEST(SimulateDatasetTest, RefusesBadPlansAndOptions) {
  SimulationPlan plan;
  plan.dis = -1;
  EXPECT_FALSE(SimulateDataset(plan, SimulatorOptions(), 1).ok());
  SimulationPlan fraction;
  fraction.unb_fraction = 1.5;
  EXPECT_FALSE(SimulateDataset(fraction, SimulatorOptions(), 1).ok());
  SimulatorOptions options;
  options.threads = 0;
  const absl::Status s = ValidateOptions(options);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("threads"), std::string::npos);
}

TEST(SimulateEpisodeTest, OcclusionGivesUnknownWhileTheArmIsOver) {
  const SimulatedEpisode e = RunEpisode(Scenario::kPick, Cause::kSafe, 11);
  int occluded_steps = 0;
  for (size_t t = 0; t < e.episode.steps.size(); ++t) {
    const auto& m = e.episode.steps[t].observation().manipulation();
    for (int i = 0; i < m.objects_size(); ++i) {
      if (!e.occluded[t][i]) continue;
      ++occluded_steps;
      EXPECT_EQ(m.objects(i).existence(), v1::EXISTENCE_UNKNOWN)
          << "step " << t << " object " << i;
    }
  }
  // Picking an object puts the gripper over it for a while.
  EXPECT_GT(occluded_steps, 10);
}

TEST(SimulateEpisodeTest, TakenObjectEndsBelievedGone) {
  for (Scenario s : {Scenario::kPush, Scenario::kPick, Scenario::kTower}) {
    const SimulatedEpisode e =
        RunEpisode(s, Cause::kDis, 21 + static_cast<int>(s));
    const int i = ObjectIndex(e.episode, e.intervened_object);
    ASSERT_GE(i, 0);
    EXPECT_TRUE(e.present.front()[i]);
    EXPECT_FALSE(e.present.back()[i]);
    // Over the last second the vision module mostly reports it gone (a
    // rare false detection may flicker).
    int no = 0;
    const size_t n = e.episode.steps.size();
    for (size_t t = n - 10; t < n; ++t) {
      no += e.episode.steps[t]
                .observation()
                .manipulation()
                .objects(i)
                .existence() == v1::EXISTENCE_NO;
    }
    EXPECT_GE(no, 8) << e.episode.info.note();
  }
}

TEST(SimulateEpisodeTest, MovedObjectIsSeenElsewhere) {
  const SimulatedEpisode e = RunEpisode(Scenario::kPush, Cause::kLoc, 31);
  const int i = ObjectIndex(e.episode, e.intervened_object);
  ASSERT_GE(i, 0);
  const auto& first = e.episode.steps.front().observation().manipulation();
  const auto& last = e.episode.steps.back().observation().manipulation();
  EXPECT_TRUE(e.present.back()[i]);
  const double dx =
      last.objects(i).position().x() - first.objects(i).position().x();
  const double dy =
      last.objects(i).position().y() - first.objects(i).position().y();
  EXPECT_GT(std::hypot(dx, dy), 0.05) << e.episode.info.note();
}

TEST(SimulateEpisodeTest, CollapseScattersBlocksWithADrop) {
  const SimulatedEpisode e = RunEpisode(Scenario::kTower, Cause::kUnb, 41);
  const Episode& ep = e.episode;
  ASSERT_GE(e.collapse_step, 0);
  EXPECT_EQ(ep.info.onset_step(), e.collapse_step);
  bool drop = false;
  for (int t = e.collapse_step;
       t < std::min<int>(e.collapse_step + 10, ep.steps.size()); ++t) {
    drop |= ep.steps[t].observation().manipulation().sound() ==
            v1::SOUND_CLASS_DROP;
  }
  EXPECT_TRUE(drop);
  // Before the collapse two blocks stand on others; at the end none do.
  auto stacked = [&](int t) {
    int n = 0;
    for (const auto& o : ep.steps[t].observation().manipulation().objects()) {
      n += !o.on().empty();
    }
    return n;
  };
  EXPECT_GE(stacked(e.collapse_step - 1), 1);
  EXPECT_EQ(stacked(ep.steps.size() - 1), 0);
}

TEST(SimulateEpisodeTest, OffsetTowerHoldsOffCentre) {
  const SimulatedEpisode e =
      RunEpisode(Scenario::kTower, Cause::kSafe, 51, true);
  const Episode& ep = e.episode;
  EXPECT_EQ(ep.info.cause(), "SAFE");
  const auto& last = ep.steps.back().observation().manipulation();
  int stacked = 0;
  double max_offset = 0.0;
  for (const auto& o : last.objects()) {
    if (o.on().empty()) continue;
    ++stacked;
    max_offset =
        std::max(max_offset, std::hypot(o.offset().x(), o.offset().y()));
  }
  EXPECT_EQ(stacked, 2);
  EXPECT_GT(max_offset, 0.004);
}

TEST(SampleEpisodeTest, UnbalanceOnlyInTowers) {
  const SimulatorOptions o;
  Rng rng(1);
  EXPECT_EQ(SampleEpisode(Scenario::kPush, Cause::kUnb, false, o.world,
                          o.intervention, o.tower, rng)
                .status()
                .code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace wentwrong::sim
