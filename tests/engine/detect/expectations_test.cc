#include "engine/detect/expectations.h"

#include <optional>
#include <string>
#include <vector>

#include "gtest/gtest.h"

namespace wentwrong::detect {
namespace {

v1::ObjectBelief Object(const std::string& id, v1::Existence existence,
                        double x, double y, double z,
                        const std::string& on = "") {
  v1::ObjectBelief o;
  o.set_id(id);
  o.set_type("block");
  o.set_existence(existence);
  o.mutable_position()->set_x(x);
  o.mutable_position()->set_y(y);
  o.mutable_position()->set_z(z);
  o.set_on(on);
  return o;
}

v1::ManipulationObservation Obs(v1::ActionType type, uint32_t phase,
                                const std::string& target,
                                const std::string& support = "") {
  v1::ManipulationObservation m;
  m.set_gripper(v1::GRIPPER_STATE_OPEN);
  m.set_finger_position(100);
  m.mutable_action()->set_type(type);
  m.mutable_action()->set_phase(phase);
  m.mutable_action()->set_target(target);
  m.mutable_action()->set_support(support);
  return m;
}

// Feeds `steps` to a fresh monitor; returns the violations and their steps.
class Runner {
 public:
  explicit Runner(const ExpectationOptions& options = {}) : monitor_(options) {}
  std::optional<Violation> Step(const v1::ManipulationObservation& m) {
    auto v = monitor_.Step(step_, m, 0.1 * step_, m.action());
    ++step_;
    if (v.has_value()) violations.push_back(*v);
    return v;
  }
  std::vector<Violation> violations;

 private:
  ExpectationMonitor monitor_;
  uint32_t step_ = 0;
};

v1::ManipulationObservation Holding(double force) {
  v1::ManipulationObservation m = Obs(v1::ACTION_TYPE_PICK_UP, 5, "block_a");
  m.set_gripper(v1::GRIPPER_STATE_CLOSED);
  m.set_finger_position(62.5);
  m.set_gripper_force(force);
  *m.add_objects() = Object("block_a", v1::EXISTENCE_UNKNOWN, 0.5, 0, 0.1);
  return m;
}

TEST(HoldAfterPickUpTest, FiresAfterPersistenceStepsWithoutForce) {
  Runner r;
  for (int t = 0; t < 5; ++t) EXPECT_FALSE(r.Step(Holding(39)).has_value());
  EXPECT_FALSE(r.Step(Holding(0.2)).has_value());
  EXPECT_FALSE(r.Step(Holding(0.1)).has_value());
  auto v = r.Step(Holding(0.3));
  ASSERT_TRUE(v.has_value());
  EXPECT_EQ(v->rule, "hold_after_pick_up");
  EXPECT_EQ(v->object, "block_a");
  EXPECT_EQ(v->step, 7u);
  EXPECT_NEAR(v->t, 0.7, 1e-9);
  EXPECT_NE(v->reason.find("block_a"), std::string::npos);
  // Fires once per hold.
  for (int t = 0; t < 5; ++t) EXPECT_FALSE(r.Step(Holding(0)).has_value());
}

TEST(HoldAfterPickUpTest, HoldsWhileCarriedAndEndsAtTheRelease) {
  Runner r;
  for (int t = 0; t < 3; ++t) r.Step(Holding(40));
  // Carried to a place: the hold is still expected.
  v1::ManipulationObservation carry = Holding(40);
  *carry.mutable_action() =
      Obs(v1::ACTION_TYPE_PUT_DOWN, 2, "block_a").action();
  r.Step(carry);
  carry.set_gripper_force(0);
  carry.set_gripper(v1::GRIPPER_STATE_OPEN);
  r.Step(carry);
  r.Step(carry);
  ASSERT_TRUE(r.Step(carry).has_value());

  // Released: an open, empty gripper is expected.
  Runner released;
  for (int t = 0; t < 3; ++t) released.Step(Holding(40));
  v1::ManipulationObservation open =
      Obs(v1::ACTION_TYPE_PUT_DOWN, 4, "block_a");
  for (int t = 0; t < 10; ++t) EXPECT_FALSE(released.Step(open).has_value());
}

TEST(HoldAfterPickUpTest, OneNoisyReadingDoesNotFire) {
  Runner r;
  for (int t = 0; t < 20; ++t) {
    EXPECT_FALSE(r.Step(Holding(t % 4 == 0 ? 1.0 : 38.0)).has_value());
  }
  ExpectationOptions strict;
  strict.persistence = 1;
  Runner once(strict);
  EXPECT_TRUE(once.Step(Holding(1.0)).has_value());
}

v1::ManipulationObservation Placed(v1::Existence existence,
                                   const std::string& on) {
  v1::ManipulationObservation m =
      Obs(v1::ACTION_TYPE_PUT_DOWN_ON, 5, "block_b", "block_a");
  *m.add_objects() = Object("block_a", v1::EXISTENCE_YES, 0.5, 0, 0.025);
  *m.add_objects() = Object("block_b", existence, 0.5, 0, 0.075, on);
  return m;
}

TEST(OnSupportAfterPutDownOnTest, FiresWhenThePlacedObjectIsSeenOffItsSupport) {
  Runner r;
  // Occluded after the release: no evidence either way.
  for (int t = 0; t < 5; ++t) {
    EXPECT_FALSE(r.Step(Placed(v1::EXISTENCE_UNKNOWN, "")).has_value());
  }
  for (int t = 0; t < 10; ++t) {
    EXPECT_FALSE(r.Step(Placed(v1::EXISTENCE_YES, "block_a")).has_value());
  }
  // The next action; the tower falls.
  v1::ManipulationObservation fallen = Placed(v1::EXISTENCE_YES, "");
  *fallen.mutable_action() =
      Obs(v1::ACTION_TYPE_MOVE_TOWARDS_OBJECT, 3, "block_c").action();
  EXPECT_FALSE(r.Step(fallen).has_value());
  EXPECT_FALSE(r.Step(fallen).has_value());
  auto v = r.Step(fallen);
  ASSERT_TRUE(v.has_value());
  EXPECT_EQ(v->rule, "on_support_after_put_down_on");
  EXPECT_EQ(v->object, "block_b");
  EXPECT_NE(v->reason.find("block_a"), std::string::npos);
}

TEST(OnSupportAfterPutDownOnTest, BeforeTheReleaseNothingIsExpected) {
  Runner r;
  v1::ManipulationObservation m = Placed(v1::EXISTENCE_YES, "");
  m.mutable_action()->set_phase(3);
  for (int t = 0; t < 10; ++t) EXPECT_FALSE(r.Step(m).has_value());
}

v1::ManipulationObservation Scene(double milk_x) {
  v1::ManipulationObservation m =
      Obs(v1::ACTION_TYPE_MOVE_TOWARDS_OBJECT, 3, "block_a");
  *m.add_objects() = Object("block_a", v1::EXISTENCE_YES, 0.5, 0, 0.025);
  *m.add_objects() = Object("milk_bottle", v1::EXISTENCE_YES, milk_x, 0.2, 0.1);
  return m;
}

TEST(UntouchedMovedTest, FiresWhenAnObjectNoActionTouchedMoves) {
  Runner r;
  const double noise[] = {0, 0.004, -0.005, 0.003, 0.006, -0.002};
  for (double n : noise) EXPECT_FALSE(r.Step(Scene(0.6 + n)).has_value());
  EXPECT_FALSE(r.Step(Scene(0.7)).has_value());
  EXPECT_FALSE(r.Step(Scene(0.75)).has_value());
  auto v = r.Step(Scene(0.8));
  ASSERT_TRUE(v.has_value());
  EXPECT_EQ(v->rule, "untouched_moved");
  EXPECT_EQ(v->object, "milk_bottle");
}

TEST(UntouchedMovedTest, WhatTheArmPushesOrCarriesMayMoveAndRestsAnew) {
  Runner r;
  v1::ManipulationObservation m = Scene(0.6);
  *m.mutable_action() = Obs(v1::ACTION_TYPE_PUSH, 4, "block_a").action();
  for (int t = 0; t < 10; ++t) {
    // The push moves its target and knocks the bottle along.
    m.mutable_objects(0)->mutable_position()->set_x(0.5 + 0.02 * t);
    m.mutable_objects(1)->mutable_position()->set_x(0.6 + 0.01 * t);
    EXPECT_FALSE(r.Step(m).has_value());
  }
  // After the push both rest where they are now.
  *m.mutable_action() = Obs(v1::ACTION_TYPE_MOVE_TO_LOCATION, 3, "").action();
  for (int t = 0; t < 10; ++t) EXPECT_FALSE(r.Step(m).has_value());
  // ... and moving again is a violation.
  m.mutable_objects(0)->mutable_position()->set_y(0.1);
  r.Step(m);
  r.Step(m);
  auto v = r.Step(m);
  ASSERT_TRUE(v.has_value());
  EXPECT_EQ(v->object, "block_a");
}

TEST(UntouchedMovedTest, TheTargetMovingBeforeTheGraspIsAViolation) {
  Runner r;
  v1::ManipulationObservation m = Scene(0.6);
  EXPECT_FALSE(r.Step(m).has_value());
  // Someone takes the target while the arm approaches it.
  m.mutable_objects(0)->mutable_position()->set_z(0.1);
  EXPECT_FALSE(r.Step(m).has_value());
  EXPECT_FALSE(r.Step(m).has_value());
  auto v = r.Step(m);
  ASSERT_TRUE(v.has_value());
  EXPECT_EQ(v->rule, "untouched_moved");
  EXPECT_EQ(v->object, "block_a");
}

TEST(ExpectationMonitorTest, ANominalPickAndPlaceFiresNothing) {
  Runner r;
  auto scene = [](v1::ActionType type, uint32_t phase, double force,
                  double block_z, v1::Existence existence,
                  const std::string& on) {
    v1::ManipulationObservation m =
        Obs(type, phase, "block_b",
            type == v1::ACTION_TYPE_PUT_DOWN_ON ? "block_a" : "");
    m.set_gripper(force > 0 ? v1::GRIPPER_STATE_CLOSED
                            : v1::GRIPPER_STATE_OPEN);
    m.set_gripper_force(force);
    *m.add_objects() = Object("block_a", v1::EXISTENCE_YES, 0.5, 0, 0.025);
    *m.add_objects() = Object("block_b", existence, 0.6, 0.1, block_z, on);
    *m.add_objects() = Object("milk_bottle", v1::EXISTENCE_YES, 0.7, -0.2, 0.1);
    return m;
  };
  using v1::EXISTENCE_UNKNOWN;
  using v1::EXISTENCE_YES;
  for (uint32_t p = 1; p <= 5; ++p) {
    r.Step(scene(v1::ACTION_TYPE_MOVE_TOWARDS_OBJECT, p, 0, 0.025,
                 EXISTENCE_YES, ""));
  }
  for (uint32_t p = 1; p <= 5; ++p) {
    const double force = p >= 4 ? 40 : 0;
    for (int k = 0; k < 3; ++k) {
      r.Step(scene(v1::ACTION_TYPE_PICK_UP, p, force, 0.025 + 0.02 * k,
                   p >= 4 ? EXISTENCE_UNKNOWN : EXISTENCE_YES, ""));
    }
  }
  for (uint32_t p = 1; p <= 6; ++p) {
    const double force = p <= 3 ? 40 : 0;
    for (int k = 0; k < 3; ++k) {
      r.Step(scene(v1::ACTION_TYPE_PUT_DOWN_ON, p, force, 0.2,
                   EXISTENCE_UNKNOWN, ""));
    }
  }
  for (int k = 0; k < 10; ++k) {
    v1::ManipulationObservation m = scene(v1::ACTION_TYPE_MOVE_TO_LOCATION, 3,
                                          0, 0.075, EXISTENCE_YES, "block_a");
    m.mutable_objects(1)->mutable_position()->set_x(0.5);
    m.mutable_objects(1)->mutable_position()->set_y(0);
    r.Step(m);
  }
  EXPECT_TRUE(r.violations.empty()) << r.violations[0].reason;
}

}  // namespace
}  // namespace wentwrong::detect
