#include "engine/fusion/raw_fusion.h"

#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "google/protobuf/util/message_differencer.h"
#include "gtest/gtest.h"

namespace wentwrong::fusion {
namespace {

constexpr int kAudio = static_cast<int>(RawSensor::kAudio);
constexpr int kGripper = static_cast<int>(RawSensor::kGripper);
constexpr int kLaser = static_cast<int>(RawSensor::kLaser);
constexpr int kObjects = static_cast<int>(RawSensor::kObjects);

v1::RawSample Gripper(double t, double finger = 100, double force = 0,
                      double x = 0.3, double y = -0.42, double z = 0.3) {
  v1::RawSample s;
  s.set_t(t);
  v1::GripperReading* g = s.mutable_gripper();
  g->set_finger_position(finger);
  g->set_force_n(force);
  g->mutable_position()->set_x(x);
  g->mutable_position()->set_y(y);
  g->mutable_position()->set_z(z);
  return s;
}

v1::RawSample Laser(double t, double d) {
  v1::RawSample s;
  s.set_t(t);
  s.mutable_laser()->set_distance_m(d);
  return s;
}

// A frame seeing `ids`, blocks in a row at y = 0.
v1::RawSample Frame(double t, const std::vector<std::string>& ids) {
  v1::RawSample s;
  s.set_t(t);
  v1::ObjectDetections* f = s.mutable_objects();
  f->mutable_camera_position()->set_x(0.05);
  f->mutable_camera_position()->set_z(0.75);
  for (const std::string& id : ids) {
    v1::ObjectDetection* d = f->add_detections();
    d->set_source(v1::ObjectDetection::SOURCE_TEMPLATE);
    d->set_id(id);
    d->set_type("block");
    d->mutable_position()->set_x(id == "a" ? 0.5 : 0.7);
    d->mutable_position()->set_z(0.025);
    d->mutable_size()->set_x(0.05);
    d->mutable_size()->set_y(0.05);
    d->mutable_size()->set_z(0.05);
    d->set_confidence(0.9);
  }
  return s;
}

v1::RawSample Audio(double t, size_t samples, uint32_t channels = 1) {
  v1::RawSample s;
  s.set_t(t);
  s.mutable_audio()->set_sample_rate_hz(16000);
  s.mutable_audio()->set_channels(channels);
  s.mutable_audio()->set_pcm16(std::string(2 * channels * samples, '\0'));
  return s;
}

// Feeds samples, expecting each accepted.
std::vector<v1::Observation> Feed(RawFusion& f,
                                  const std::vector<v1::RawSample>& samples) {
  std::vector<v1::Observation> ticks;
  for (const v1::RawSample& s : samples) {
    const std::optional<RawRefusal> r = f.Add(s, &ticks);
    EXPECT_FALSE(r) << s.t() << ": " << r->field << ": " << r->message;
  }
  return ticks;
}

v1::Existence ExistenceOf(const v1::Observation& o, const std::string& id) {
  for (const v1::ObjectBelief& b : o.manipulation().objects()) {
    if (b.id() == id) return b.existence();
  }
  return v1::EXISTENCE_UNSPECIFIED;
}

TEST(RawFusionTest, NothingOpenBeforeTheFirstSample) {
  RawFusion f(RawFusionOptions(), nullptr);
  EXPECT_TRUE(std::isinf(f.open_tick_t()));
  std::vector<v1::Observation> ticks;
  f.Flush(&ticks);
  EXPECT_TRUE(ticks.empty());
  EXPECT_EQ(f.stats().ticks, 0u);
}

TEST(RawFusionTest, TickClosesAfterTheMaxWaitInRobotTime) {
  RawFusion f(RawFusionOptions(), nullptr);
  // Tick 0's window is [-0.05, 0.05); it closes at 0.05 + 0.3.
  EXPECT_TRUE(Feed(f, {Gripper(0.0), Gripper(0.2), Gripper(0.34)}).empty());
  EXPECT_DOUBLE_EQ(f.open_tick_t(), 0.0);
  std::vector<v1::Observation> ticks = Feed(f, {Gripper(0.35)});
  ASSERT_EQ(ticks.size(), 1u);
  EXPECT_DOUBLE_EQ(ticks[0].t(), 0.0);
  EXPECT_DOUBLE_EQ(f.open_tick_t(), 0.1);
  // A sample far ahead closes every tick up to its own wait.
  ticks = Feed(f, {Gripper(1.0)});
  ASSERT_EQ(ticks.size(), 6u);  // ticks 0.1 .. 0.6
  EXPECT_DOUBLE_EQ(ticks[0].t(), 0.1);
  EXPECT_DOUBLE_EQ(ticks[5].t(), 0.6);
  EXPECT_EQ(ticks[2].t(), 0.3);  // k / 10, not k * 0.1
  EXPECT_EQ(f.stats().ticks, 7u);
}

TEST(RawFusionTest, FlushClosesUpToTheNewestSampleAndIsIdempotent) {
  RawFusion f(RawFusionOptions(), nullptr);
  Feed(f, {Gripper(0.0), Gripper(0.26)});
  std::vector<v1::Observation> ticks;
  f.Flush(&ticks);
  ASSERT_EQ(ticks.size(), 4u);  // 0.26 is in tick 0.3's window
  EXPECT_DOUBLE_EQ(ticks.back().t(), 0.3);
  f.Flush(&ticks);
  EXPECT_EQ(ticks.size(), 4u);
  EXPECT_DOUBLE_EQ(f.open_tick_t(), 0.4);
}

TEST(RawFusionTest, GripperNearestTheTickElseHeld) {
  RawFusion f(RawFusionOptions(), nullptr);
  Feed(f, {Gripper(0.02, 90), Gripper(0.04, 10), Gripper(0.085, 80),
           Gripper(0.11, 70), Gripper(0.14, 30)});
  std::vector<v1::Observation> ticks = Feed(f, {Laser(0.9, 0.2)});
  ASSERT_EQ(ticks.size(), 6u);  // 0.9 closes ticks up to 0.5
  // Tick 0: readings 0.02 and 0.04; the nearest is 0.02.
  EXPECT_DOUBLE_EQ(ticks[0].manipulation().finger_position(), 90);
  EXPECT_EQ(ticks[0].manipulation().gripper(), v1::GRIPPER_STATE_OPEN);
  // Tick 0.1: 0.11 is nearer than 0.085 and 0.14.
  EXPECT_DOUBLE_EQ(ticks[1].manipulation().finger_position(), 70);
  // Tick 0.2 has none: it holds the newest, 0.14's.
  EXPECT_DOUBLE_EQ(ticks[2].manipulation().finger_position(), 30);
  EXPECT_EQ(ticks[2].manipulation().gripper(), v1::GRIPPER_STATE_CLOSED);
  EXPECT_EQ(f.stats().missing[kGripper], 4u);  // ticks 0.2 .. 0.5
  // The laser reported only after: nothing held, nothing missing.
  EXPECT_DOUBLE_EQ(ticks[0].manipulation().laser_distance_m(), 0.8);
  EXPECT_EQ(f.stats().missing[kLaser], 0u);
}

TEST(RawFusionTest, NoGripperReadingYet) {
  RawFusion f(RawFusionOptions(), nullptr);
  const std::vector<v1::Observation> ticks =
      Feed(f, {Laser(0.0, 0.3), Laser(0.4, 0.31)});
  ASSERT_EQ(ticks.size(), 1u);
  EXPECT_EQ(ticks[0].manipulation().gripper(), v1::GRIPPER_STATE_UNSPECIFIED);
  EXPECT_EQ(ticks[0].manipulation().sound(), v1::SOUND_CLASS_NO_SOUND);
  EXPECT_DOUBLE_EQ(ticks[0].manipulation().laser_distance_m(), 0.3);
  EXPECT_EQ(f.stats().missing[kGripper], 0u);
}

TEST(RawFusionTest, SlowSensorDoesNotStall) {
  RawFusion f(RawFusionOptions(), nullptr);
  std::vector<v1::RawSample> samples = {Laser(0.0, 0.5)};
  for (int i = 0; i <= 50; ++i) samples.push_back(Gripper(0.02 * i));
  const std::vector<v1::Observation> ticks = Feed(f, samples);
  EXPECT_EQ(ticks.size(), 7u);  // up to 1.0 s - 0.35 s
  EXPECT_DOUBLE_EQ(ticks.back().manipulation().laser_distance_m(), 0.5);
  EXPECT_EQ(f.stats().missing[kLaser], 6u);
}

TEST(RawFusionTest, LateSamplesCountedAndUsedFromTheNextTick) {
  RawFusion f(RawFusionOptions(), nullptr);
  Feed(f, {Frame(0.0, {"a"}), Gripper(0.0, 100)});
  std::vector<v1::Observation> ticks = Feed(f, {Gripper(0.5, 100)});
  ASSERT_EQ(ticks.size(), 2u);
  // A laser reading for tick 0, long closed: late, and the held value.
  ticks = Feed(f, {Laser(0.01, 0.42)});
  EXPECT_TRUE(ticks.empty());
  EXPECT_EQ(f.stats().late[kLaser], 1u);
  // A late frame seeing b: b is believed from the next tick on.
  Feed(f, {Frame(0.05, {"a", "b"})});
  EXPECT_EQ(f.stats().late[kObjects], 1u);
  ticks = Feed(f, {Gripper(0.6, 100)});
  ASSERT_EQ(ticks.size(), 1u);
  EXPECT_DOUBLE_EQ(ticks[0].t(), 0.2);
  EXPECT_DOUBLE_EQ(ticks[0].manipulation().laser_distance_m(), 0.42);
  EXPECT_EQ(ExistenceOf(ticks[0], "b"), v1::EXISTENCE_YES);
}

TEST(RawFusionTest, FramesAppliedInTimeOrderWithinTheirWindow) {
  RawFusion f(RawFusionOptions(), nullptr);
  // Tick 0 sees a; ticks 0.1, 0.2 and 0.3 see nothing: a is gone at 0.3.
  const std::vector<v1::Observation> ticks =
      Feed(f, {Frame(0.0, {"a"}), Frame(0.07, {}), Frame(0.17, {}),
               Frame(0.27, {}), Gripper(0.7)});
  ASSERT_EQ(ticks.size(), 4u);
  EXPECT_EQ(ExistenceOf(ticks[0], "a"), v1::EXISTENCE_YES);
  EXPECT_EQ(ExistenceOf(ticks[1], "a"), v1::EXISTENCE_YES);
  EXPECT_EQ(ExistenceOf(ticks[2], "a"), v1::EXISTENCE_YES);
  EXPECT_EQ(ExistenceOf(ticks[3], "a"), v1::EXISTENCE_NO);
  // Two frames in one window both count.
  RawFusion g(RawFusionOptions(), nullptr);
  const std::vector<v1::Observation> two =
      Feed(g, {Frame(0.0, {"a"}), Frame(0.06, {}), Frame(0.09, {}),
               Frame(0.12, {}), Gripper(0.5)});
  ASSERT_EQ(two.size(), 2u);
  EXPECT_EQ(ExistenceOf(two[1], "a"), v1::EXISTENCE_NO);
  EXPECT_EQ(g.stats().missing[kObjects], 0u);
}

TEST(RawFusionTest, OcclusionFromTheGripperReadings) {
  RawFusion f(RawFusionOptions(), nullptr);
  std::vector<v1::RawSample> samples = {Gripper(0.0), Frame(0.0, {"a"})};
  // The arm hovers over a from 0.1 s on; the camera no longer lists it.
  for (int k = 1; k <= 6; ++k) {
    samples.push_back(Gripper(0.1 * k - 0.01, 100, 0, 0.5, 0.0, 0.15));
    samples.push_back(Frame(0.1 * k, {}));
  }
  std::vector<v1::Observation> ticks = Feed(f, samples);
  f.Flush(&ticks);
  ASSERT_EQ(ticks.size(), 7u);
  for (size_t k = 1; k < ticks.size(); ++k) {
    EXPECT_EQ(ExistenceOf(ticks[k], "a"), v1::EXISTENCE_UNKNOWN) << k;
  }
}

TEST(RawFusionTest, HeldObjectNotGoneWhileCarriedAway) {
  RawFusion f(RawFusionOptions(), nullptr);
  std::vector<v1::RawSample> samples = {Gripper(0.0), Frame(0.0, {"a", "b"})};
  // Closed on a (fingers at 62.5 with 14 N), then carried to the far side.
  for (int k = 1; k <= 20; ++k) {
    const double x = k < 5 ? 0.5 : 0.5 - 0.03 * (k - 4);
    const double y = k < 5 ? 0.0 : -0.03 * (k - 4);
    samples.push_back(Gripper(0.1 * k - 0.01, 62.5, 14.0, x, y, 0.06));
    samples.push_back(Frame(0.1 * k, {"b"}));
  }
  std::vector<v1::Observation> ticks = Feed(f, samples);
  f.Flush(&ticks);
  ASSERT_EQ(ticks.size(), 21u);
  for (size_t k = 1; k < ticks.size(); ++k) {
    EXPECT_EQ(ExistenceOf(ticks[k], "a"), v1::EXISTENCE_UNKNOWN) << k;
    EXPECT_EQ(ticks[k].manipulation().gripper(), v1::GRIPPER_STATE_CLOSED);
  }
  EXPECT_EQ(ExistenceOf(ticks.back(), "b"), v1::EXISTENCE_YES);
}

TEST(RawFusionTest, RefusedSamplesChangeNothing) {
  RawFusion f(RawFusionOptions(), nullptr);
  Feed(f, {Gripper(0.0, 90), Gripper(0.2, 90)});
  std::vector<v1::Observation> ticks;
  // Time going back for the gripper.
  std::optional<RawRefusal> r = f.Add(Gripper(0.1, 10), &ticks);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->code, absl::StatusCode::kOutOfRange);
  EXPECT_EQ(r->field, "raw.t");
  // A far jump would close thousands of empty ticks: refused.
  r = f.Add(Gripper(1e6), &ticks);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->code, absl::StatusCode::kOutOfRange);
  // A bad value.
  r = f.Add(Gripper(0.5, 150), &ticks);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->field, "raw.gripper.finger_position");
  r = f.Add(v1::RawSample(), &ticks);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->field, "raw.kind");
  EXPECT_TRUE(ticks.empty());
  EXPECT_EQ(f.stats().refused[kGripper], 3u);
  EXPECT_EQ(f.stats().refused_no_kind, 1u);
  EXPECT_EQ(f.stats().accepted[kGripper], 2u);
  // The session goes on as if they never came.
  ticks = Feed(f, {Gripper(0.36, 90)});
  ASSERT_EQ(ticks.size(), 1u);
  EXPECT_DOUBLE_EQ(ticks[0].manipulation().finger_position(), 90);
}

TEST(RawFusionTest, AudioFormatFixedBySessionAndOverlapsRefused) {
  RawFusion f(RawFusionOptions(), nullptr);
  Feed(f, {Audio(0.0, 1024)});
  std::vector<v1::Observation> ticks;
  std::optional<RawRefusal> r = f.Add(Audio(0.064, 1024, 2), &ticks);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->field, "raw.audio.channels");
  r = f.Add(Audio(0.05, 1024), &ticks);  // overlaps [0, 0.064)
  ASSERT_TRUE(r);
  EXPECT_EQ(r->code, absl::StatusCode::kOutOfRange);
  EXPECT_EQ(f.stats().refused[kAudio], 2u);
  // Contiguous chunks pass; without a classifier every tick is NO_SOUND.
  std::vector<v1::RawSample> chunks;
  for (int i = 1; i < 10; ++i) chunks.push_back(Audio(0.064 * i, 1024));
  ticks = Feed(f, chunks);
  ASSERT_EQ(ticks.size(), 3u);  // a chunk at 0.576 closes ticks 0 .. 0.2
  for (const v1::Observation& o : ticks) {
    EXPECT_EQ(o.manipulation().sound(), v1::SOUND_CLASS_NO_SOUND);
  }
  EXPECT_EQ(f.stats().missing[kAudio], 0u);
  EXPECT_EQ(f.stats().accepted[kAudio], 10u);
}

TEST(RawFusionTest, PendingFramesBounded) {
  RawFusionOptions o;
  o.max_pending_frames = 3;
  RawFusion f(o, nullptr);
  Feed(f, {Frame(0.0, {"a"}), Frame(0.0, {"a"}), Frame(0.01, {"a"})});
  std::vector<v1::Observation> ticks;
  std::optional<RawRefusal> r = f.Add(Frame(0.02, {"a"}), &ticks);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->code, absl::StatusCode::kResourceExhausted);
  EXPECT_EQ(r->field, "raw.objects");
  // Once their tick closes there is room again.
  Feed(f, {Gripper(0.4)});
  EXPECT_FALSE(f.Add(Frame(0.45, {"a"}), &ticks));
}

TEST(RawFusionTest, PendingReadingsBounded) {
  RawFusionOptions o;
  o.max_pending_readings = 16;
  RawFusion f(o, nullptr);
  std::vector<v1::RawSample> flood;
  for (int i = 0; i < 10000; ++i) flood.push_back(Gripper(0.001, 10));
  flood.push_back(Gripper(0.002, 90));
  std::vector<v1::Observation> ticks = Feed(f, flood);
  EXPECT_TRUE(ticks.empty());
  ticks = Feed(f, {Gripper(0.4, 50)});
  ASSERT_EQ(ticks.size(), 1u);
  // The newest of the flood survives; nearest to 0 among those kept.
  EXPECT_DOUBLE_EQ(ticks[0].manipulation().finger_position(), 10);
  EXPECT_EQ(f.stats().accepted[kGripper], 10002u);
}

TEST(RawFusionTest, LateAndStereoAudio) {
  RawFusion f(RawFusionOptions(), nullptr);
  Feed(f, {Gripper(0.0), Gripper(0.5)});  // closes ticks 0 and 0.1
  std::vector<v1::Observation> ticks = Feed(f, {Audio(0.1, 320, 2)});
  EXPECT_TRUE(ticks.empty());
  EXPECT_EQ(f.stats().late[kAudio], 1u);
  ticks = Feed(f, {Audio(0.16, 3200, 2)});  // 0.16 .. 0.36 s, on time
  EXPECT_EQ(f.stats().late[kAudio], 1u);
  f.Flush(&ticks);
  ASSERT_EQ(ticks.size(), 4u);  // 0.2 .. 0.5
  EXPECT_EQ(ticks[0].manipulation().sound(), v1::SOUND_CLASS_NO_SOUND);
  // The audio ends at 0.36 s: ticks 0.4 and 0.5 miss it.
  EXPECT_EQ(f.stats().missing[kAudio], 2u);
}

TEST(RawFusionTest, Deterministic) {
  std::vector<v1::RawSample> samples;
  for (int i = 0; i < 100; ++i) {
    samples.push_back(Gripper(0.02 * i + 0.007, 100 - i % 50, i % 7, 0.5,
                              0.001 * i, 0.1 + 0.002 * i));
    if (i % 5 == 0) samples.push_back(Frame(0.02 * i + 0.009, {"a", "b"}));
  }
  RawFusion a(RawFusionOptions(), nullptr);
  RawFusion b(RawFusionOptions(), nullptr);
  std::vector<v1::Observation> x = Feed(a, samples);
  std::vector<v1::Observation> y = Feed(b, samples);
  a.Flush(&x);
  b.Flush(&y);
  ASSERT_EQ(x.size(), y.size());
  ASSERT_EQ(x.size(), 21u);
  for (size_t i = 0; i < x.size(); ++i) {
    EXPECT_TRUE(google::protobuf::util::MessageDifferencer::Equals(x[i], y[i]))
        << i;
  }
}

TEST(RawFusionTest, OptionsThatWouldNeverCloseATickTakeTheirDefaults) {
  RawFusionOptions o;
  o.tick_seconds = 0;
  o.max_wait_seconds = std::numeric_limits<double>::quiet_NaN();
  RawFusion f(o, nullptr);
  const std::vector<v1::Observation> ticks =
      Feed(f, {Gripper(0.0), Gripper(0.36)});
  ASSERT_EQ(ticks.size(), 1u);
  EXPECT_DOUBLE_EQ(ticks[0].t(), 0.0);
}

TEST(RawFusionTest, SensorNames) {
  EXPECT_STREQ(RawSensorName(RawSensor::kAudio), "audio");
  EXPECT_STREQ(RawSensorName(RawSensor::kGripper), "gripper");
  EXPECT_STREQ(RawSensorName(RawSensor::kLaser), "laser");
  EXPECT_STREQ(RawSensorName(RawSensor::kObjects), "objects");
}

}  // namespace
}  // namespace wentwrong::fusion
