#include "sim/sensors.h"

#include <cmath>

#include "gtest/gtest.h"

namespace wentwrong::sim {
namespace {

World OneBlock() {
  World w;
  ObjectState a;
  a.spec = {"block_a", "block", {0.05, 0.05, 0.05}, 0.06};
  a.pos = {0.65, 0.10, 0.025};
  ObjectState m;
  m.spec = {"milk_bottle", "milk_bottle", {0.065, 0.065, 0.20}, 0.5};
  m.pos = {0.55, -0.25, 0.10};
  w.objects = {a, m};
  w.gripper = {0.30, -0.42, 0.30};  // home, beside the table
  return w;
}

// Vision without random misses or false detections.
VisionOptions Clean() {
  VisionOptions o;
  o.miss_start_prob = 0.0;
  o.clutter_miss_start_prob = 0.0;
  o.false_detection_prob = 0.0;
  o.clutter_false_detection_prob = 0.0;
  o.handled_miss_prob = 0.0;
  return o;
}

v1::Existence ExistenceAfter(VisionModel& vision, const World& w, Rng& rng,
                             int object) {
  v1::ManipulationObservation obs;
  vision.Observe(w, rng, &obs);
  return obs.objects(object).existence();
}

TEST(VisionModelTest, GripperOverAnObjectMakesItUnknown) {
  World w = OneBlock();
  VisionModel vision(Clean(), WorldOptions(), w);
  Rng rng(1);
  EXPECT_EQ(ExistenceAfter(vision, w, rng, 0), v1::EXISTENCE_YES);
  w.gripper = {0.65, 0.10, 0.15};  // hovering 10 cm over block_a
  EXPECT_TRUE(vision.Occluded(w, 0));
  EXPECT_FALSE(vision.Occluded(w, 1));
  v1::ManipulationObservation obs;
  vision.Observe(w, rng, &obs);
  EXPECT_EQ(obs.objects(0).existence(), v1::EXISTENCE_UNKNOWN);
  EXPECT_EQ(obs.objects(1).existence(), v1::EXISTENCE_YES);
  // The belief keeps the last position while updates are suspended.
  EXPECT_NEAR(obs.objects(0).position().x(), 0.65, 0.03);
  w.gripper = {0.30, -0.42, 0.30};
  EXPECT_EQ(ExistenceAfter(vision, w, rng, 0), v1::EXISTENCE_YES);
}

TEST(VisionModelTest, HeldObjectIsUnknown) {
  World w = OneBlock();
  VisionModel vision(Clean(), WorldOptions(), w);
  Rng rng(2);
  w.objects[0].held = true;
  w.held = 0;
  w.gripper = {0.45, 0.0, 0.30};
  w.objects[0].pos = {0.45, 0.0, 0.265};
  EXPECT_EQ(ExistenceAfter(vision, w, rng, 0), v1::EXISTENCE_UNKNOWN);
}

TEST(VisionModelTest, ObjectTakenAwayBecomesNoAfterMisses) {
  World w = OneBlock();
  VisionOptions options = Clean();
  options.misses_to_no = 3;
  VisionModel vision(options, WorldOptions(), w);
  Rng rng(3);
  w.objects[1].present = false;
  EXPECT_EQ(ExistenceAfter(vision, w, rng, 1), v1::EXISTENCE_YES);
  EXPECT_EQ(ExistenceAfter(vision, w, rng, 1), v1::EXISTENCE_YES);
  EXPECT_EQ(ExistenceAfter(vision, w, rng, 1), v1::EXISTENCE_NO);
  EXPECT_EQ(ExistenceAfter(vision, w, rng, 1), v1::EXISTENCE_NO);
  EXPECT_EQ(ExistenceAfter(vision, w, rng, 0), v1::EXISTENCE_YES);
}

TEST(VisionModelTest, OutOfViewIsNotSeen) {
  World w = OneBlock();
  VisionModel vision(Clean(), WorldOptions(), w);
  Rng rng(4);
  w.objects[0].pos = {0.65, 0.75, 0.2};  // carried off to the side
  for (int i = 0; i < 3; ++i) ExistenceAfter(vision, w, rng, 0);
  EXPECT_EQ(ExistenceAfter(vision, w, rng, 0), v1::EXISTENCE_NO);
}

TEST(VisionModelTest, OnRelationAndOffsetFollowTheBeliefs) {
  World w = OneBlock();
  ObjectState b = w.objects[0];
  b.spec.id = "block_b";
  b.pos = {0.66, 0.10, 0.075};
  b.on = "block_a";
  w.objects.push_back(b);
  VisionOptions options = Clean();
  options.position_noise_m = 0.0;
  VisionModel vision(options, WorldOptions(), w);
  Rng rng(5);
  v1::ManipulationObservation obs;
  vision.Observe(w, rng, &obs);
  ASSERT_EQ(obs.objects_size(), 3);
  EXPECT_EQ(obs.objects(2).on(), "block_a");
  EXPECT_NEAR(obs.objects(2).offset().x(), 0.01, 1e-4);
  EXPECT_NEAR(obs.objects(2).offset().z(), 0.05, 1e-4);
  EXPECT_EQ(obs.objects(0).on(), "");
}

TEST(VisionModelTest, UnseenObjectKeepsItsLastRelation) {
  World w = OneBlock();
  ObjectState b = w.objects[0];
  b.spec.id = "block_b";
  b.pos = {0.66, 0.10, 0.075};
  b.on = "block_a";
  w.objects.push_back(b);
  VisionModel vision(Clean(), WorldOptions(), w);
  Rng rng(10);
  v1::ManipulationObservation obs;
  vision.Observe(w, rng, &obs);
  EXPECT_EQ(obs.objects(2).on(), "block_a");
  // block_b falls off while the gripper hovers over the tower: the belief
  // is suspended and still reads stacked.
  w.objects[2].on.clear();
  w.objects[2].pos = {0.75, 0.12, 0.025};
  w.gripper = {0.70, 0.11, 0.15};
  ASSERT_TRUE(vision.Occluded(w, 2));
  vision.Observe(w, rng, &obs);
  EXPECT_EQ(obs.objects(2).existence(), v1::EXISTENCE_UNKNOWN);
  EXPECT_EQ(obs.objects(2).on(), "block_a");
  // Seen again, it is where it fell and on nothing.
  w.gripper = {0.30, -0.42, 0.30};
  vision.Observe(w, rng, &obs);
  EXPECT_EQ(obs.objects(2).existence(), v1::EXISTENCE_YES);
  EXPECT_EQ(obs.objects(2).on(), "");
  EXPECT_NEAR(obs.objects(2).position().x(), 0.75, 0.02);
}

TEST(VisionModelTest, RoundsWithoutNegativeZero) {
  // -0 does not survive the JSON files; a reading that rounds to zero must
  // be +0 so that a written data set reads back equal.
  World w = OneBlock();
  w.objects[0].pos = {0.65, -0.0003, 0.025};
  VisionOptions options = Clean();
  options.position_noise_m = 0.0;
  VisionModel vision(options, WorldOptions(), w);
  Rng rng(9);
  v1::ManipulationObservation obs;
  vision.Observe(w, rng, &obs);
  EXPECT_EQ(obs.objects(0).position().y(), 0.0);
  EXPECT_FALSE(std::signbit(obs.objects(0).position().y()));
}

TEST(SoundModelTest, DropsAndEgoNoiseFollowTheConfusions) {
  SoundOptions options;
  options.drop_as_drop = 1.0;
  options.drop_as_ego = 0.0;
  options.ego_as_ego = 1.0;
  options.ego_as_drop = 0.0;
  options.quiet_as_ego = 0.0;
  options.quiet_as_drop = 0.0;
  SoundModel sound(options);
  Rng rng(6);
  EXPECT_EQ(sound.Classify(0.0, false, rng), v1::SOUND_CLASS_NO_SOUND);
  EXPECT_EQ(sound.Classify(0.02, false, rng), v1::SOUND_CLASS_EGO_NOISE);
  sound.AddDrop(2);
  EXPECT_EQ(sound.Classify(0.0, false, rng), v1::SOUND_CLASS_DROP);
  EXPECT_EQ(sound.Classify(0.0, false, rng), v1::SOUND_CLASS_DROP);
  EXPECT_EQ(sound.Classify(0.0, false, rng), v1::SOUND_CLASS_NO_SOUND);
}

TEST(SoundModelTest, DropSoundsAreOneImpactPerStepAndOverlapsAddUp) {
  SoundModel sound{SoundOptions()};
  Rng rng(8);
  sound.Classify(0.0, false, rng);
  EXPECT_EQ(sound.last_impacts(), 0);
  sound.AddDrop(3);
  sound.Classify(0.0, false, rng);
  EXPECT_EQ(sound.last_impacts(), 1);
  sound.AddDrop(1);  // a second drop during the first
  sound.Classify(0.0, false, rng);
  EXPECT_EQ(sound.last_impacts(), 2);
  sound.Classify(0.0, false, rng);
  EXPECT_EQ(sound.last_impacts(), 1);
  sound.Classify(0.0, false, rng);
  EXPECT_EQ(sound.last_impacts(), 0);
}

TEST(SoundModelTest, CountingImpactsDrawsNothingExtra) {
  SoundModel a{SoundOptions()};
  Rng rng_a(9);
  Rng rng_b(9);
  // The verdicts and the generator's state match a model whose drops
  // were counted the old way: one uniform per step.
  for (int i = 0; i < 50; ++i) {
    if (i % 7 == 0) a.AddDrop(1 + i % 3);
    a.Classify(i % 2 == 0 ? 0.0 : 0.02, false, rng_a);
    rng_b.Uniform();
  }
  EXPECT_EQ(rng_a.Uniform(), rng_b.Uniform());
}

TEST(EgoEffortTest, ZeroWhenQuietRisingWithTravel) {
  const SoundOptions o;
  EXPECT_EQ(EgoEffort(o, 0.0, false), 0.0);
  EXPECT_EQ(EgoEffort(o, o.ego_motion_m, false), 0.0);
  EXPECT_EQ(EgoEffort(o, 0.0, true), 0.5);
  EXPECT_GT(EgoEffort(o, 0.006, false), 0.5);
  EXPECT_LT(EgoEffort(o, 0.006, false), 1.0);
  EXPECT_EQ(EgoEffort(o, 0.02, false), 1.0);
  EXPECT_EQ(EgoEffort(o, 0.05, false), 1.0);
}

TEST(VisionModelTest, DetectionsAreWhatTheBeliefsWereUpdatedFrom) {
  World w = OneBlock();
  VisionModel vision(Clean(), WorldOptions(), w);
  Rng rng(10);
  v1::ManipulationObservation obs;
  vision.Observe(w, rng, &obs);
  ASSERT_EQ(vision.detections().detections_size(), 2);
  const v1::ObjectDetection& d = vision.detections().detections(0);
  EXPECT_EQ(d.source(), v1::ObjectDetection::SOURCE_TEMPLATE);
  EXPECT_EQ(d.id(), "block_a");
  EXPECT_EQ(d.type(), "block");
  EXPECT_EQ(d.size().z(), 0.05);
  EXPECT_NEAR(d.position().x(), obs.objects(0).position().x(), 0.0005);
  EXPECT_EQ(vision.detections().camera_position().z(), WorldOptions().camera_z);
  // An occluded object is not in the frame.
  w.gripper = {0.65, 0.10, 0.15};
  vision.Observe(w, rng, &obs);
  ASSERT_EQ(vision.detections().detections_size(), 1);
  EXPECT_EQ(vision.detections().detections(0).id(), "milk_bottle");
}

TEST(SoundModelTest, DefaultClassifierConfusesSometimes) {
  SoundModel sound{SoundOptions()};
  Rng rng(7);
  int ego = 0;
  int drop = 0;
  for (int i = 0; i < 2000; ++i) {
    const v1::SoundClass c = sound.Classify(0.02, false, rng);
    ego += c == v1::SOUND_CLASS_EGO_NOISE;
    drop += c == v1::SOUND_CLASS_DROP;
  }
  // Ego noise is mostly, not always, recognised; a few drops are heard.
  EXPECT_GT(ego, 1400);
  EXPECT_LT(ego, 1900);
  EXPECT_GT(drop, 10);
}

TEST(ProprioceptionTest, ReadingsStayInTheirRanges) {
  World w = OneBlock();
  w.gripper = {0.65, 0.10, 0.20};
  w.finger = 100.0;
  w.gripper_open = true;
  w.grip_force_n = 40.0;  // beyond the sensor's range
  Rng rng(8);
  for (int i = 0; i < 200; ++i) {
    v1::ManipulationObservation obs;
    ReadProprioception(ProprioOptions(), w, rng, &obs);
    EXPECT_GE(obs.laser_distance_m(), 0.0);
    EXPECT_LE(obs.laser_distance_m(), 0.8);
    EXPECT_LE(obs.finger_position(), 100.0);
    EXPECT_LE(obs.gripper_force(), 100.0);
    EXPECT_EQ(obs.gripper(), v1::GRIPPER_STATE_OPEN);
  }
}

}  // namespace
}  // namespace wentwrong::sim
