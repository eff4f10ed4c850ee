// SLIP, the opt-in cause: the carried object slips out of the gripper.
// What the robot's sensors show of it, and that asking for none leaves a
// data set as it was.
#include <cmath>
#include <string>

#include "engine/data/dataset.h"
#include "gtest/gtest.h"
#include "sim/simulator.h"
#include "tests/sim/episode_helpers.h"

namespace wentwrong::sim {
namespace {

const v1::ManipulationObservation& At(const Episode& e, int t) {
  return e.steps[t].observation().manipulation();
}

TEST(SlipTest, TheGripperLosesWhatItCarries) {
  int episodes = 0;
  int heard = 0;
  for (Scenario s : {Scenario::kPick, Scenario::kTower}) {
    for (uint64_t seed = 1; seed <= 6; ++seed) {
      const SimulatedEpisode e =
          RunEpisode(s, Cause::kSlip, seed * 7 + static_cast<int>(s));
      const Episode& ep = e.episode;
      SCOPED_TRACE(ep.info.note());
      ASSERT_EQ(ep.info.cause(), "SLIP");
      const int onset = ep.info.onset_step();
      ASSERT_GT(onset, 0);
      ASSERT_LT(onset + 10, static_cast<int>(ep.steps.size()));
      EXPECT_EQ(ep.steps[onset - 1].label(), "SAFE");
      EXPECT_EQ(ep.steps[onset].label(), "SLIP");
      EXPECT_EQ(ep.steps.back().label(), "SLIP");
      // Holding before: force on closed fingers; after: the fingers close
      // on nothing and the force is gone.
      EXPECT_GT(At(ep, onset - 1).gripper_force(), 20.0);
      EXPECT_GT(At(ep, onset - 1).finger_position(), 20.0);
      EXPECT_LT(At(ep, onset + 5).gripper_force(), 5.0);
      EXPECT_LT(At(ep, onset + 5).finger_position(), 5.0);
      // It falls with a drop (which the sound classifier may miss).
      bool drop = false;
      for (int t = onset; t < onset + 10; ++t) {
        drop |= At(ep, t).sound() == v1::SOUND_CLASS_DROP;
      }
      ++episodes;
      heard += drop;
      // The object lies on the table away from the gripper at the end,
      // and the vision sees it there.
      const int i = ObjectIndex(ep, e.intervened_object);
      ASSERT_GE(i, 0);
      const size_t last = ep.steps.size() - 1;
      if (!e.present[last][i]) continue;  // rolled off the table
      const Vec3d g = e.gripper[last];
      const auto& belief = At(ep, last).objects(i);
      EXPECT_GT(
          std::hypot(belief.position().x() - g.x, belief.position().y() - g.y),
          0.10);
      EXPECT_LT(belief.position().z(), 0.15);
    }
  }
  EXPECT_GE(heard, episodes * 2 / 3);
}

TEST(SlipTest, OnlyWhileCarrying) {
  const SimulatorOptions o;
  Rng rng(1);
  const absl::Status s = SampleEpisode(Scenario::kPush, Cause::kSlip, false,
                                       o.world, o.intervention, o.tower, rng)
                             .status();
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("SLIP"), std::string::npos);
}

TEST(SlipTest, OptInAddsTheClassAndTheEpisodesLast) {
  SimulationPlan plan;
  plan.dis = 2;
  plan.loc = 2;
  plan.tower = 2;
  const absl::StatusOr<Dataset> without =
      SimulateDataset(plan, SimulatorOptions(), 3);
  ASSERT_TRUE(without.ok()) << without.status();
  ASSERT_EQ(without->info.classes_size(), 4);
  plan.slip = 4;
  const absl::StatusOr<Dataset> with =
      SimulateDataset(plan, SimulatorOptions(), 3);
  ASSERT_TRUE(with.ok()) << with.status();
  ASSERT_EQ(with->info.classes_size(), 5);
  EXPECT_EQ(with->info.classes(4), "SLIP");
  int slips = 0;
  for (const Episode& e : with->episodes) {
    slips += e.info.cause() == "SLIP";
    EXPECT_TRUE(ValidateEpisode(with->info, e, e.info.id()).ok())
        << e.info.id();
  }
  EXPECT_EQ(slips, 4);
  plan.slip = -1;
  EXPECT_EQ(SimulateDataset(plan, SimulatorOptions(), 3).status().code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace wentwrong::sim
