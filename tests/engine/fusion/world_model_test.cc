#include "engine/fusion/world_model.h"

#include <cmath>
#include <string>

#include "gtest/gtest.h"

namespace wentwrong::fusion {
namespace {

constexpr double kBlock = 0.05;

v1::Vec3 V(double x, double y, double z) {
  v1::Vec3 v;
  v.set_x(x);
  v.set_y(y);
  v.set_z(z);
  return v;
}

class Frame {
 public:
  Frame() { *f_.mutable_camera_position() = V(0.05, 0.0, 0.75); }
  Frame& Template(const std::string& id, double x, double y, double z,
                  double confidence = 0.9) {
    v1::ObjectDetection* d = f_.add_detections();
    d->set_source(v1::ObjectDetection::SOURCE_TEMPLATE);
    d->set_id(id);
    d->set_type("block");
    *d->mutable_position() = V(x, y, z);
    *d->mutable_size() = V(kBlock, kBlock, kBlock);
    d->set_confidence(confidence);
    return *this;
  }
  Frame& Segment(double x, double y, double z) {
    v1::ObjectDetection* d = f_.add_detections();
    d->set_source(v1::ObjectDetection::SOURCE_SEGMENT);
    *d->mutable_position() = V(x, y, z);
    *d->mutable_size() = V(0.04, 0.04, 0.04);
    d->set_confidence(0.5);
    return *this;
  }
  const v1::ObjectDetections& get() const { return f_; }

 private:
  v1::ObjectDetections f_;
};

// The gripper far from everything (home, beside the table).
GripperPose Away() {
  GripperPose g;
  g.position = V(0.30, -0.42, 0.30);
  return g;
}

GripperPose At(double x, double y, double z, bool holding = false) {
  GripperPose g;
  g.position = V(x, y, z);
  g.holding = holding;
  return g;
}

const v1::ObjectBelief* Find(const v1::ManipulationObservation& m,
                             const std::string& id) {
  for (const v1::ObjectBelief& b : m.objects()) {
    if (b.id() == id) return &b;
  }
  return nullptr;
}

v1::Existence Existence(const WorldModel& w, const std::string& id) {
  v1::ManipulationObservation m;
  w.Beliefs(&m);
  const v1::ObjectBelief* b = Find(m, id);
  return b == nullptr ? v1::EXISTENCE_UNSPECIFIED : b->existence();
}

v1::ObjectBelief Belief(const WorldModel& w, const std::string& id) {
  v1::ManipulationObservation m;
  w.Beliefs(&m);
  const v1::ObjectBelief* b = Find(m, id);
  return b == nullptr ? v1::ObjectBelief() : *b;
}

TEST(WorldModelTest, ObjectsInTheOrderFirstSeen) {
  WorldModel w{WorldModelOptions()};
  w.Update(Frame().Template("b", 0.6, 0.1, 0.025).get(), Away());
  w.Update(Frame()
               .Template("a", 0.5, -0.1, 0.025)
               .Template("b", 0.6, 0.1, 0.025)
               .get(),
           Away());
  v1::ManipulationObservation m;
  w.Beliefs(&m);
  ASSERT_EQ(m.objects_size(), 2);
  EXPECT_EQ(m.objects(0).id(), "b");
  EXPECT_EQ(m.objects(1).id(), "a");
  EXPECT_EQ(m.objects(0).type(), "block");
  EXPECT_EQ(m.objects(1).existence(), v1::EXISTENCE_YES);
}

TEST(WorldModelTest, GoneAfterConsecutiveMisses) {
  WorldModel w{WorldModelOptions()};
  const Frame seen = Frame().Template("a", 0.5, 0.0, 0.025);
  w.Update(seen.get(), Away());
  w.Update(Frame().get(), Away());
  w.Update(Frame().get(), Away());
  EXPECT_EQ(Existence(w, "a"), v1::EXISTENCE_YES);  // two misses: flicker
  w.Update(seen.get(), Away());                     // misses start over
  w.Update(Frame().get(), Away());
  w.Update(Frame().get(), Away());
  EXPECT_EQ(Existence(w, "a"), v1::EXISTENCE_YES);
  w.Update(Frame().get(), Away());
  EXPECT_EQ(Existence(w, "a"), v1::EXISTENCE_NO);
  EXPECT_TRUE(Belief(w, "a").on().empty());
  w.Update(seen.get(), Away());
  EXPECT_EQ(Existence(w, "a"), v1::EXISTENCE_YES);  // sightings_to_yes = 1
}

TEST(WorldModelTest, SightingsToYes) {
  WorldModelOptions o;
  o.sightings_to_yes = 2;
  o.misses_to_no = 1;
  WorldModel w(o);
  const Frame seen = Frame().Template("a", 0.5, 0.0, 0.025);
  w.Update(seen.get(), Away());
  w.Update(Frame().get(), Away());
  EXPECT_EQ(Existence(w, "a"), v1::EXISTENCE_NO);
  w.Update(seen.get(), Away());
  EXPECT_EQ(Existence(w, "a"), v1::EXISTENCE_NO);
  w.Update(seen.get(), Away());
  EXPECT_EQ(Existence(w, "a"), v1::EXISTENCE_YES);
}

TEST(WorldModelTest, LowConfidenceIgnored) {
  WorldModel w{WorldModelOptions()};
  w.Update(Frame().Template("a", 0.5, 0.0, 0.025, 0.2).get(), Away());
  EXPECT_EQ(Existence(w, "a"), v1::EXISTENCE_UNSPECIFIED);  // unknown id
}

TEST(WorldModelTest, OccludedByTheGripperIsUnknownWithoutMisses) {
  WorldModel w{WorldModelOptions()};
  w.Update(Frame().Template("a", 0.5, 0.0, 0.025).get(), Away());
  w.Update(Frame().get(), Away());  // one miss
  // Hovering 10 cm over it: occluded for three frames.
  for (int i = 0; i < 3; ++i) w.Update(Frame().get(), At(0.5, 0.01, 0.15));
  EXPECT_EQ(Existence(w, "a"), v1::EXISTENCE_UNKNOWN);
  // Out of the way again: the miss before the occlusion still counts, as
  // in the simulator.
  w.Update(Frame().get(), Away());
  EXPECT_EQ(Existence(w, "a"), v1::EXISTENCE_UNKNOWN);
  w.Update(Frame().get(), Away());
  EXPECT_EQ(Existence(w, "a"), v1::EXISTENCE_NO);
}

TEST(WorldModelTest, BelievedGoneCanBeOccludedToo) {
  // As in the simulator: it may have been missed while still there.
  WorldModel w{WorldModelOptions()};
  w.Update(Frame().Template("a", 0.5, 0.0, 0.025).get(), Away());
  for (int i = 0; i < 3; ++i) w.Update(Frame().get(), Away());
  ASSERT_EQ(Existence(w, "a"), v1::EXISTENCE_NO);
  w.Update(Frame().get(), At(0.5, 0.0, 0.15));
  EXPECT_EQ(Existence(w, "a"), v1::EXISTENCE_UNKNOWN);
  w.Update(Frame().get(), Away());  // still missed: gone again
  EXPECT_EQ(Existence(w, "a"), v1::EXISTENCE_NO);
}

TEST(WorldModelTest, OccludedOnTheCamerasLineOfSight) {
  WorldModel w{WorldModelOptions()};
  w.Update(Frame().Template("a", 0.65, 0.0, 0.025).get(), Away());
  // Halfway between the camera (0.05, 0, 0.75) and the block's top.
  for (int i = 0; i < 4; ++i) w.Update(Frame().get(), At(0.35, 0.0, 0.4));
  EXPECT_EQ(Existence(w, "a"), v1::EXISTENCE_UNKNOWN);
}

TEST(WorldModelTest, MoveGripperRejudgesOcclusionWithoutMisses) {
  WorldModel w{WorldModelOptions()};
  w.Update(Frame().Template("a", 0.5, 0.0, 0.025).get(), Away());
  for (int i = 0; i < 5; ++i) w.MoveGripper(Away());
  EXPECT_EQ(Existence(w, "a"), v1::EXISTENCE_YES);
  w.MoveGripper(At(0.5, 0.0, 0.1));
  EXPECT_EQ(Existence(w, "a"), v1::EXISTENCE_UNKNOWN);
}

TEST(WorldModelTest, SeenWhateverTheGeometry) {
  WorldModel w{WorldModelOptions()};
  w.Update(Frame().Template("a", 0.5, 0.0, 0.025).get(), At(0.5, 0.0, 0.1));
  EXPECT_EQ(Existence(w, "a"), v1::EXISTENCE_YES);
}

TEST(WorldModelTest, HeldObjectStaysUnknownWhileCarriedAway) {
  WorldModel w{WorldModelOptions()};
  const Frame both =
      Frame().Template("a", 0.5, 0.0, 0.025).Template("b", 0.7, 0.2, 0.025);
  w.Update(both.get(), Away());
  // Down on a, the fingers close on it.
  w.Update(Frame().Template("b", 0.7, 0.2, 0.025).get(),
           At(0.51, 0.0, 0.04, true));
  EXPECT_EQ(w.held(), "a");
  EXPECT_EQ(Existence(w, "a"), v1::EXISTENCE_UNKNOWN);
  // Carried far away: not in the frames, never believed gone.
  for (int i = 0; i < 10; ++i) {
    w.Update(Frame().Template("b", 0.7, 0.2, 0.025).get(),
             At(0.51 - 0.02 * i, -0.03 * i, 0.2, true));
  }
  EXPECT_EQ(Existence(w, "a"), v1::EXISTENCE_UNKNOWN);
  // The reported position is the last one seen, as the simulator keeps it.
  EXPECT_DOUBLE_EQ(Belief(w, "a").position().x(), 0.5);
  // Set down at (0.33, -0.27) and released; the gripper over it still
  // hides it, at its new place.
  w.Update(Frame().Template("b", 0.7, 0.2, 0.025).get(),
           At(0.34, -0.27, 0.04, true));
  for (int i = 0; i < 5; ++i) {
    w.Update(Frame().Template("b", 0.7, 0.2, 0.025).get(),
             At(0.33, -0.27, 0.06 + 0.02 * i));
  }
  EXPECT_EQ(w.held(), "");
  EXPECT_EQ(Existence(w, "a"), v1::EXISTENCE_UNKNOWN);
  w.Update(both.get(), Away());  // an old detection would be far from here
  v1::Vec3 moved = V(0.33, -0.27, 0.025);
  w.Update(Frame()
               .Template("a", moved.x(), moved.y(), moved.z())
               .Template("b", 0.7, 0.2, 0.025)
               .get(),
           Away());
  EXPECT_EQ(Existence(w, "a"), v1::EXISTENCE_YES);
  EXPECT_DOUBLE_EQ(Belief(w, "a").position().x(), 0.33);  // taken at once
}

TEST(WorldModelTest, HeldObjectsDetectionsIgnored) {
  WorldModel w{WorldModelOptions()};
  w.Update(Frame().Template("a", 0.5, 0.0, 0.025).get(), Away());
  w.Update(Frame().Template("a", 0.5, 0.0, 0.12).get(),
           At(0.5, 0.0, 0.15, true));
  EXPECT_EQ(Existence(w, "a"), v1::EXISTENCE_UNKNOWN);
  EXPECT_DOUBLE_EQ(Belief(w, "a").position().z(), 0.025);
}

TEST(WorldModelTest, PushedObjectHiddenWhereTheFingersTookIt) {
  WorldModel w{WorldModelOptions()};
  w.Update(Frame().Template("a", 0.5, 0.0, 0.025).get(), Away());
  // Shut fingers pressing on a from behind (-x), pushing it 12 cm along +x:
  // it stays hidden in front of them, never missed.
  GripperPose push = At(0.44, 0.0, 0.065);
  push.pushing = true;
  for (int i = 0; i <= 12; ++i) {
    push.position.set_x(0.44 + 0.01 * i);
    w.Update(Frame().get(), push);
    EXPECT_EQ(Existence(w, "a"), v1::EXISTENCE_UNKNOWN) << i;
  }
  // Without following, a believed at 0.5 would be 8 cm from the gripper
  // and missed.
  for (int i = 0; i < 3; ++i) w.Update(Frame().get(), At(0.56, 0.0, 0.08));
  EXPECT_EQ(Existence(w, "a"), v1::EXISTENCE_UNKNOWN);
  EXPECT_DOUBLE_EQ(Belief(w, "a").position().x(), 0.5);  // last seen
  // An object behind the fingers does not follow them.
  WorldModel v{WorldModelOptions()};
  v.Update(Frame().Template("a", 0.5, 0.0, 0.025).get(), Away());
  push.position.set_x(0.52);
  for (int i = 0; i <= 12; ++i) {
    push.position.set_x(0.52 + 0.01 * i);
    v.Update(Frame().get(), push);
  }
  EXPECT_EQ(Existence(v, "a"), v1::EXISTENCE_NO);
}

TEST(WorldModelTest, TheTopOfAStackIsHeldNotTheBlockUnderIt) {
  WorldModel w{WorldModelOptions()};
  const Frame tower = Frame()
                          .Template("base", 0.6, 0.0, 0.025)
                          .Template("top", 0.605, 0.0, 0.075);
  w.Update(tower.get(), Away());
  // The palm just under the top block's top, nearer the base's centre
  // horizontally.
  w.Update(Frame().get(), At(0.601, 0.0, 0.09, true));
  EXPECT_EQ(w.held(), "top");
  EXPECT_EQ(Existence(w, "top"), v1::EXISTENCE_UNKNOWN);
}

TEST(WorldModelTest, NothingNearTheFingersIsNotHeld) {
  WorldModel w{WorldModelOptions()};
  w.Update(Frame().Template("a", 0.5, 0.0, 0.025).get(), Away());
  w.Update(Frame().Template("a", 0.5, 0.0, 0.025).get(),
           At(0.7, 0.2, 0.04, true));
  EXPECT_EQ(w.held(), "");
  EXPECT_EQ(Existence(w, "a"), v1::EXISTENCE_YES);
}

TEST(WorldModelTest, DetectionsTakenAsTheyAreByDefault) {
  WorldModel w{WorldModelOptions()};
  w.Update(Frame().Template("a", 0.5, 0.0, 0.025).get(), Away());
  w.Update(Frame().Template("a", 0.51, 0.0, 0.025).get(), Away());
  EXPECT_DOUBLE_EQ(Belief(w, "a").position().x(), 0.51);
}

TEST(WorldModelTest, SmallMovesSmoothedJumpsTakenAtOnce) {
  WorldModelOptions o;
  o.smoothing_gain = 0.6;
  WorldModel w(o);
  w.Update(Frame().Template("a", 0.5, 0.0, 0.025).get(), Away());
  w.Update(Frame().Template("a", 0.51, 0.0, 0.025).get(), Away());
  EXPECT_DOUBLE_EQ(Belief(w, "a").position().x(), 0.506);  // 0.6 of the way
  w.Update(Frame().Template("a", 0.6, 0.0, 0.025).get(), Away());
  EXPECT_DOUBLE_EQ(Belief(w, "a").position().x(), 0.6);
}

TEST(WorldModelTest, PositionsRoundedToTheQuantum) {
  WorldModel w{WorldModelOptions()};
  w.Update(Frame().Template("a", 0.50049, -0.0004, 0.02551).get(), Away());
  const v1::ObjectBelief b = Belief(w, "a");
  EXPECT_DOUBLE_EQ(b.position().x(), 0.5);
  EXPECT_DOUBLE_EQ(b.position().y(), 0.0);
  EXPECT_FALSE(std::signbit(b.position().y()));  // never -0
  EXPECT_DOUBLE_EQ(b.position().z(), 0.026);
}

TEST(WorldModelTest, OnRelationInferredWithOffset) {
  WorldModel w{WorldModelOptions()};
  const Frame tower = Frame()
                          .Template("base", 0.6, 0.0, 0.025)
                          .Template("top", 0.615, -0.01, 0.077);
  w.Update(tower.get(), Away());
  v1::ObjectBelief top = Belief(w, "top");
  EXPECT_EQ(top.on(), "base");
  EXPECT_DOUBLE_EQ(top.offset().x(), 0.015);
  EXPECT_DOUBLE_EQ(top.offset().y(), -0.01);
  EXPECT_DOUBLE_EQ(top.offset().z(), 0.052);
  EXPECT_TRUE(Belief(w, "base").on().empty());
  // Unseen, the relation is kept.
  w.Update(Frame().Template("base", 0.6, 0.0, 0.025).get(), Away());
  EXPECT_EQ(Belief(w, "top").on(), "base");
  // Seen beside it (footprints apart): on the table.
  w.Update(Frame()
               .Template("base", 0.6, 0.0, 0.025)
               .Template("top", 0.7, 0.0, 0.025)
               .get(),
           Away());
  EXPECT_TRUE(Belief(w, "top").on().empty());
  EXPECT_FALSE(Belief(w, "top").has_offset());
  // Lifted well above the base: not on it.
  w.Update(Frame()
               .Template("base", 0.6, 0.0, 0.025)
               .Template("top", 0.6, 0.0, 0.12)
               .get(),
           Away());
  EXPECT_TRUE(Belief(w, "top").on().empty());
}

TEST(WorldModelTest, NoRelationOnceGone) {
  WorldModel w{WorldModelOptions()};
  w.Update(Frame()
               .Template("base", 0.6, 0.0, 0.025)
               .Template("top", 0.6, 0.0, 0.075)
               .get(),
           Away());
  ASSERT_EQ(Belief(w, "top").on(), "base");
  for (int i = 0; i < 3; ++i) {
    w.Update(Frame().Template("base", 0.6, 0.0, 0.025).get(), Away());
  }
  EXPECT_EQ(Existence(w, "top"), v1::EXISTENCE_NO);
  EXPECT_TRUE(Belief(w, "top").on().empty());
}

TEST(WorldModelTest, SegmentsTrackedApartFromObjects) {
  WorldModel w{WorldModelOptions()};
  w.Update(Frame().Template("a", 0.5, 0.0, 0.025).Segment(0.8, 0.3, 0.02).get(),
           Away());
  ASSERT_EQ(w.segments().size(), 1u);
  EXPECT_DOUBLE_EQ(w.segments()[0].x(), 0.8);
  v1::ManipulationObservation m;
  w.Beliefs(&m);
  EXPECT_EQ(m.objects_size(), 1);  // segments are not objects
  // The same segment a little further: still one.
  w.Update(
      Frame().Template("a", 0.5, 0.0, 0.025).Segment(0.81, 0.3, 0.02).get(),
      Away());
  ASSERT_EQ(w.segments().size(), 1u);
  EXPECT_DOUBLE_EQ(w.segments()[0].x(), 0.81);
  // A segment at a believed object is that object: no new segment, and it
  // does not count as seeing it.
  w.Update(Frame().Segment(0.5, 0.0, 0.03).Segment(0.81, 0.3, 0.02).get(),
           Away());
  w.Update(Frame().Segment(0.5, 0.0, 0.03).Segment(0.81, 0.3, 0.02).get(),
           Away());
  EXPECT_EQ(w.segments().size(), 1u);
  w.Update(Frame().Segment(0.5, 0.0, 0.03).Segment(0.81, 0.3, 0.02).get(),
           Away());
  EXPECT_EQ(Existence(w, "a"), v1::EXISTENCE_NO);
  // Missed three frames: forgotten.
  for (int i = 0; i < 3; ++i) w.Update(Frame().get(), Away());
  EXPECT_TRUE(w.segments().empty());
}

TEST(WorldModelTest, TracksBounded) {
  WorldModelOptions o;
  o.max_tracks = 3;
  WorldModel w(o);
  Frame f;
  for (int i = 0; i < 5; ++i) f.Segment(0.3 + 0.1 * i, 0.3, 0.02);
  f.Template("a", 0.5, -0.2, 0.025);
  for (int i = 0; i < 5; ++i) {
    w.Update(f.get(), Away());
    EXPECT_EQ(w.segments().size(), 2u);
  }
  v1::ManipulationObservation m;
  w.Beliefs(&m);
  EXPECT_EQ(m.objects_size(), 1);
  EXPECT_EQ(w.dropped(), 3u * 5u);
}

}  // namespace
}  // namespace wentwrong::fusion
