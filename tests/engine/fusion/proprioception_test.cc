#include "engine/fusion/proprioception.h"

#include "gtest/gtest.h"

namespace wentwrong::fusion {
namespace {

v1::GripperReading Reading(double finger, double force_n) {
  v1::GripperReading r;
  r.set_finger_position(finger);
  r.set_force_n(force_n);
  return r;
}

v1::GripperState State(double finger, double force_n,
                       v1::GripperState previous) {
  v1::ManipulationObservation out;
  FuseGripper(ProprioceptionOptions(), Reading(finger, force_n), previous,
              &out);
  return out.gripper();
}

TEST(ProprioceptionTest, ForceNormalisedOverTheSensorRange) {
  v1::ManipulationObservation out;
  const ProprioceptionOptions o;
  FuseGripper(o, Reading(100, 17.5), v1::GRIPPER_STATE_OPEN, &out);
  EXPECT_DOUBLE_EQ(out.gripper_force(), 50.0);
  FuseGripper(o, Reading(100, 70.0), v1::GRIPPER_STATE_OPEN, &out);
  EXPECT_DOUBLE_EQ(out.gripper_force(), 100.0);  // clipped
  FuseGripper(o, Reading(100, 0.0), v1::GRIPPER_STATE_OPEN, &out);
  EXPECT_DOUBLE_EQ(out.gripper_force(), 0.0);
  FuseGripper(o, Reading(100, 13.8), v1::GRIPPER_STATE_OPEN, &out);
  EXPECT_DOUBLE_EQ(out.gripper_force(), 39.4);  // rounded to 0.1
}

TEST(ProprioceptionTest, FingerPositionRoundedAndClipped) {
  v1::ManipulationObservation out;
  FuseGripper(ProprioceptionOptions(), Reading(62.537, 0),
              v1::GRIPPER_STATE_OPEN, &out);
  EXPECT_DOUBLE_EQ(out.finger_position(), 62.5);
  FuseGripper(ProprioceptionOptions(), Reading(120, 0), v1::GRIPPER_STATE_OPEN,
              &out);
  EXPECT_DOUBLE_EQ(out.finger_position(), 100.0);
}

TEST(ProprioceptionTest, StateHasHysteresis) {
  EXPECT_EQ(State(90, 0, v1::GRIPPER_STATE_CLOSED), v1::GRIPPER_STATE_OPEN);
  EXPECT_EQ(State(10, 0, v1::GRIPPER_STATE_OPEN), v1::GRIPPER_STATE_CLOSED);
  // Between the thresholds the state stays as it was.
  EXPECT_EQ(State(50, 0, v1::GRIPPER_STATE_OPEN), v1::GRIPPER_STATE_OPEN);
  EXPECT_EQ(State(50, 0, v1::GRIPPER_STATE_CLOSED), v1::GRIPPER_STATE_CLOSED);
  EXPECT_EQ(State(59.9, 0, v1::GRIPPER_STATE_CLOSED), v1::GRIPPER_STATE_CLOSED);
  EXPECT_EQ(State(40.1, 0, v1::GRIPPER_STATE_OPEN), v1::GRIPPER_STATE_OPEN);
  // At rest between them with no history: closed.
  EXPECT_EQ(State(50, 0, v1::GRIPPER_STATE_UNSPECIFIED),
            v1::GRIPPER_STATE_CLOSED);
}

TEST(ProprioceptionTest, MovingFingersFollowTheCommandAtOnce) {
  v1::ManipulationObservation out;
  const ProprioceptionOptions o;
  // Closing from 100 to 70: not below 40 yet, but closing.
  FuseGripper(o, Reading(70, 0), v1::GRIPPER_STATE_OPEN, &out, 100);
  EXPECT_EQ(out.gripper(), v1::GRIPPER_STATE_CLOSED);
  // Opening from 10 to 45: not above 60 yet, but opening.
  FuseGripper(o, Reading(45, 0), v1::GRIPPER_STATE_CLOSED, &out, 10);
  EXPECT_EQ(out.gripper(), v1::GRIPPER_STATE_OPEN);
  // Noise is not motion.
  FuseGripper(o, Reading(50, 0), v1::GRIPPER_STATE_OPEN, &out, 51);
  EXPECT_EQ(out.gripper(), v1::GRIPPER_STATE_OPEN);
  FuseGripper(o, Reading(50, 0), v1::GRIPPER_STATE_CLOSED, &out, 49);
  EXPECT_EQ(out.gripper(), v1::GRIPPER_STATE_CLOSED);
  // The previous position unknown: the thresholds alone.
  FuseGripper(o, Reading(70, 0), v1::GRIPPER_STATE_OPEN, &out);
  EXPECT_EQ(out.gripper(), v1::GRIPPER_STATE_OPEN);
}

TEST(ProprioceptionTest, HoldingIsClosedWhateverTheFingers) {
  // A 5 cm block keeps the fingers at 62.5 while they press on it.
  EXPECT_TRUE(Holding(ProprioceptionOptions(), Reading(62.5, 13.8)));
  EXPECT_EQ(State(62.5, 13.8, v1::GRIPPER_STATE_OPEN),
            v1::GRIPPER_STATE_CLOSED);
  EXPECT_EQ(State(62.5, 0.1, v1::GRIPPER_STATE_OPEN), v1::GRIPPER_STATE_OPEN);
  // Shut fingers pushing something do not hold it.
  EXPECT_FALSE(Holding(ProprioceptionOptions(), Reading(0.5, 6.0)));
  EXPECT_FALSE(Holding(ProprioceptionOptions(), Reading(62.5, 2.9)));
  EXPECT_TRUE(Pushing(ProprioceptionOptions(), Reading(0.5, 6.0)));
  EXPECT_FALSE(Pushing(ProprioceptionOptions(), Reading(0.5, 0.2)));
  EXPECT_FALSE(Pushing(ProprioceptionOptions(), Reading(62.5, 13.8)));
}

TEST(ProprioceptionTest, LaserClippedToRangeAndRounded) {
  const ProprioceptionOptions o;
  v1::LaserReading l;
  l.set_distance_m(0.12345);
  EXPECT_DOUBLE_EQ(FuseLaser(o, l), 0.123);
  l.set_distance_m(2.0);
  EXPECT_DOUBLE_EQ(FuseLaser(o, l), 0.8);
  l.set_distance_m(-0.1);
  EXPECT_DOUBLE_EQ(FuseLaser(o, l), 0.0);
}

}  // namespace
}  // namespace wentwrong::fusion
