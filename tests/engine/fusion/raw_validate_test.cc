#include "engine/fusion/raw_validate.h"

#include <cmath>
#include <limits>
#include <string>

#include "gtest/gtest.h"

namespace wentwrong::fusion {
namespace {

constexpr double kNan = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

v1::RawSample Audio(double t, uint32_t rate = 16000, uint32_t channels = 1,
                    size_t bytes = 2048) {
  v1::RawSample s;
  s.set_t(t);
  s.mutable_audio()->set_sample_rate_hz(rate);
  s.mutable_audio()->set_channels(channels);
  s.mutable_audio()->set_pcm16(std::string(bytes, '\0'));
  return s;
}

v1::RawSample Gripper(double t, double finger = 100, double force = 0) {
  v1::RawSample s;
  s.set_t(t);
  s.mutable_gripper()->set_finger_position(finger);
  s.mutable_gripper()->set_force_n(force);
  return s;
}

v1::RawSample Laser(double t, double d) {
  v1::RawSample s;
  s.set_t(t);
  s.mutable_laser()->set_distance_m(d);
  return s;
}

v1::RawSample Frame(double t, int n = 1) {
  v1::RawSample s;
  s.set_t(t);
  s.mutable_objects();
  for (int i = 0; i < n; ++i) {
    v1::ObjectDetection* d = s.mutable_objects()->add_detections();
    d->set_source(v1::ObjectDetection::SOURCE_TEMPLATE);
    d->set_id("obj_" + std::to_string(i));
    d->mutable_size()->set_x(0.05);
    d->set_confidence(0.9);
  }
  return s;
}

// The refusal of `s` in a fresh session, or an empty one.
RawRefusal Check(const v1::RawSample& s,
                 const RawValidationState& state = RawValidationState(),
                 const RawFusionOptions& options = RawFusionOptions()) {
  return ValidateRawSample(s, options, state)
      .value_or(RawRefusal{absl::StatusCode::kOk, "", ""});
}

TEST(RawValidateTest, GoodSamplesPass) {
  EXPECT_EQ(Check(Audio(0)).code, absl::StatusCode::kOk);
  EXPECT_EQ(Check(Audio(0, 48000, 2, 4096)).code, absl::StatusCode::kOk);
  EXPECT_EQ(Check(Gripper(0.1, 62.5, 13.8)).code, absl::StatusCode::kOk);
  EXPECT_EQ(Check(Laser(0.2, 0.3)).code, absl::StatusCode::kOk);
  EXPECT_EQ(Check(Frame(0.3, 7)).code, absl::StatusCode::kOk);
  EXPECT_EQ(Check(Frame(0.3, 0)).code, absl::StatusCode::kOk);  // saw nothing
}

TEST(RawValidateTest, MissingKind) {
  v1::RawSample s;
  s.set_t(1.0);
  EXPECT_EQ(Check(s).field, "raw.kind");
  EXPECT_EQ(Check(s).code, absl::StatusCode::kInvalidArgument);
  EXPECT_FALSE(SensorOf(s));
}

TEST(RawValidateTest, TimeMustBeFiniteNonNegativeAndInOrder) {
  for (double t : {kNan, kInf, -kInf, -0.001}) {
    const RawRefusal r = Check(Gripper(t));
    EXPECT_EQ(r.field, "raw.t") << t;
    EXPECT_EQ(r.code, absl::StatusCode::kInvalidArgument) << t;
  }
  RawValidationState state;
  state.newest_t = 2.0;
  state.last_t[static_cast<int>(RawSensor::kGripper)] = 1.5;
  const RawRefusal back = Check(Gripper(1.4), state);
  EXPECT_EQ(back.code, absl::StatusCode::kOutOfRange);
  EXPECT_EQ(back.field, "raw.t");
  EXPECT_NE(back.message.find("gripper"), std::string::npos) << back.message;
  EXPECT_EQ(Check(Gripper(1.5), state).code, absl::StatusCode::kOk);
  // Another sensor's time is its own.
  EXPECT_EQ(Check(Laser(1.4, 0.3), state).code, absl::StatusCode::kOk);
}

TEST(RawValidateTest, TimeJumpRefused) {
  RawValidationState state;
  state.newest_t = 10.0;
  EXPECT_EQ(Check(Laser(15.0, 0.3), state).code, absl::StatusCode::kOk);
  const RawRefusal r = Check(Laser(15.01, 0.3), state);
  EXPECT_EQ(r.code, absl::StatusCode::kOutOfRange);
  EXPECT_EQ(r.field, "raw.t");
  EXPECT_EQ(Check(Laser(1e9, 0.3)).code, absl::StatusCode::kOutOfRange);
}

TEST(RawValidateTest, AudioFormat) {
  EXPECT_EQ(Check(Audio(0, 0)).field, "raw.audio.sample_rate_hz");
  EXPECT_EQ(Check(Audio(0, 4000)).field, "raw.audio.sample_rate_hz");
  EXPECT_EQ(Check(Audio(0, 96000)).field, "raw.audio.sample_rate_hz");
  EXPECT_EQ(Check(Audio(0, 16000, 0)).field, "raw.audio.channels");
  EXPECT_EQ(Check(Audio(0, 16000, 3, 6)).field, "raw.audio.channels");
  RawValidationState state;
  state.sample_rate_hz = 16000;
  state.channels = 1;
  const RawRefusal rate = Check(Audio(0, 44100), state);
  EXPECT_EQ(rate.field, "raw.audio.sample_rate_hz");
  EXPECT_NE(rate.message.find("16000"), std::string::npos) << rate.message;
  EXPECT_EQ(Check(Audio(0, 16000, 2), state).field, "raw.audio.channels");
  EXPECT_EQ(Check(Audio(0, 16000, 1), state).code, absl::StatusCode::kOk);
}

TEST(RawValidateTest, AudioBytes) {
  EXPECT_EQ(Check(Audio(0, 16000, 1, 0)).field, "raw.audio.pcm16");
  const RawRefusal odd = Check(Audio(0, 16000, 1, 2047));
  EXPECT_EQ(odd.field, "raw.audio.pcm16");
  EXPECT_EQ(odd.code, absl::StatusCode::kInvalidArgument);
  EXPECT_NE(odd.message.find("2047"), std::string::npos) << odd.message;
  // Stereo needs whole frames of 4 bytes.
  EXPECT_EQ(Check(Audio(0, 16000, 2, 2046)).field, "raw.audio.pcm16");
  const RawRefusal big = Check(Audio(0, 16000, 1, 65538));
  EXPECT_EQ(big.code, absl::StatusCode::kResourceExhausted);
  EXPECT_EQ(big.field, "raw.audio.pcm16");
  EXPECT_EQ(Check(Audio(0, 16000, 1, 65536)).code, absl::StatusCode::kOk);
}

TEST(RawValidateTest, AudioChunksMustNotOverlap) {
  RawValidationState state;
  state.sample_rate_hz = 16000;
  state.channels = 1;
  state.audio_end_t = 0.064;
  state.newest_t = 0.064;
  state.last_t[static_cast<int>(RawSensor::kAudio)] = 0.0;
  const RawRefusal r = Check(Audio(0.05), state);
  EXPECT_EQ(r.code, absl::StatusCode::kOutOfRange);
  EXPECT_EQ(r.field, "raw.t");
  EXPECT_EQ(Check(Audio(0.064), state).code, absl::StatusCode::kOk);
  EXPECT_EQ(Check(Audio(0.06399999), state).code, absl::StatusCode::kOk);
  EXPECT_EQ(Check(Audio(0.5), state).code, absl::StatusCode::kOk);  // a gap
}

TEST(RawValidateTest, Detections) {
  v1::RawSample s = Frame(0, 3);
  s.mutable_objects()->mutable_detections(2)->mutable_position()->set_x(kNan);
  EXPECT_EQ(Check(s).field, "raw.objects.detections[2].position.x");
  s = Frame(0, 3);
  s.mutable_objects()->mutable_detections(1)->mutable_position()->set_z(kInf);
  EXPECT_EQ(Check(s).field, "raw.objects.detections[1].position.z");
  s = Frame(0, 3);
  s.mutable_objects()->mutable_detections(1)->mutable_size()->set_y(-0.01);
  EXPECT_EQ(Check(s).field, "raw.objects.detections[1].size.y");
  s = Frame(0, 3);
  s.mutable_objects()->mutable_detections(0)->set_confidence(1.5);
  EXPECT_EQ(Check(s).field, "raw.objects.detections[0].confidence");
  s.mutable_objects()->mutable_detections(0)->set_confidence(kNan);
  EXPECT_EQ(Check(s).field, "raw.objects.detections[0].confidence");
  s.mutable_objects()->mutable_detections(0)->set_confidence(-0.1);
  EXPECT_EQ(Check(s).field, "raw.objects.detections[0].confidence");
  s = Frame(0, 3);
  s.mutable_objects()->mutable_detections(1)->clear_id();
  EXPECT_EQ(Check(s).field, "raw.objects.detections[1].id");
  s = Frame(0, 3);
  s.mutable_objects()->mutable_detections(2)->set_id("obj_0");
  const RawRefusal dup = Check(s);
  EXPECT_EQ(dup.field, "raw.objects.detections[2].id");
  EXPECT_NE(dup.message.find("obj_0"), std::string::npos) << dup.message;
  s = Frame(0, 3);
  s.mutable_objects()->mutable_detections(1)->set_source(
      v1::ObjectDetection::SOURCE_UNSPECIFIED);
  EXPECT_EQ(Check(s).field, "raw.objects.detections[1].source");
  s = Frame(0, 1);
  s.mutable_objects()->mutable_camera_position()->set_y(kNan);
  EXPECT_EQ(Check(s).field, "raw.objects.camera_position.y");
  // Segments carry no id, and two may share none.
  s = Frame(0, 0);
  for (int i = 0; i < 2; ++i) {
    v1::ObjectDetection* d = s.mutable_objects()->add_detections();
    d->set_source(v1::ObjectDetection::SOURCE_SEGMENT);
    d->set_confidence(0.5);
  }
  EXPECT_EQ(Check(s).code, absl::StatusCode::kOk);
}

TEST(RawValidateTest, DetectionNamesAreLimitedAndQuotedBounded) {
  RawFusionOptions o;
  o.max_id_bytes = 16;
  v1::RawSample s = Frame(0, 2);
  s.mutable_objects()->mutable_detections(1)->set_id(std::string(16, 'i'));
  s.mutable_objects()->mutable_detections(1)->set_type(std::string(16, 't'));
  EXPECT_EQ(Check(s, RawValidationState(), o).code, absl::StatusCode::kOk);
  s.mutable_objects()->mutable_detections(1)->set_id(std::string(1 << 20, 'i'));
  RawRefusal r = Check(s, RawValidationState(), o);
  EXPECT_EQ(r.code, absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(r.field, "raw.objects.detections[1].id");
  EXPECT_NE(r.message.find("--max-id-bytes"), std::string::npos);
  EXPECT_LT(r.message.size(), 300u);
  s = Frame(0, 1);
  s.mutable_objects()->mutable_detections(0)->set_type(std::string(17, 't'));
  EXPECT_EQ(Check(s, RawValidationState(), o).field,
            "raw.objects.detections[0].type");
  // A long id detected twice is quoted, not echoed whole.
  o.max_id_bytes = 1 << 20;
  s = Frame(0, 2);
  for (int i = 0; i < 2; ++i) {
    s.mutable_objects()->mutable_detections(i)->set_id(
        std::string(1 << 20, 'd'));
  }
  r = Check(s, RawValidationState(), o);
  EXPECT_EQ(r.field, "raw.objects.detections[1].id");
  EXPECT_LT(r.message.size(), 300u);
}

TEST(RawValidateTest, TooManyDetections) {
  RawFusionOptions o;
  o.max_detections = 4;
  EXPECT_EQ(Check(Frame(0, 4), RawValidationState(), o).code,
            absl::StatusCode::kOk);
  const RawRefusal r = Check(Frame(0, 5), RawValidationState(), o);
  EXPECT_EQ(r.code, absl::StatusCode::kResourceExhausted);
  EXPECT_EQ(r.field, "raw.objects.detections");
}

TEST(RawValidateTest, GripperAndLaser) {
  for (double f : {-0.1, 100.1, kNan}) {
    EXPECT_EQ(Check(Gripper(0, f)).field, "raw.gripper.finger_position") << f;
  }
  EXPECT_EQ(Check(Gripper(0, 50, -1)).field, "raw.gripper.force_n");
  EXPECT_EQ(Check(Gripper(0, 50, kNan)).field, "raw.gripper.force_n");
  v1::RawSample g = Gripper(0);
  g.mutable_gripper()->mutable_position()->set_x(kNan);
  EXPECT_EQ(Check(g).field, "raw.gripper.position.x");
  EXPECT_EQ(Check(Laser(0, -0.01)).field, "raw.laser.distance_m");
  EXPECT_EQ(Check(Laser(0, kNan)).field, "raw.laser.distance_m");
}

}  // namespace
}  // namespace wentwrong::fusion

namespace wentwrong::fusion {
namespace {

TEST(RawFusionOptionsTest, DefaultsPassAndEachRangeNamesItsField) {
  EXPECT_TRUE(ValidateRawFusionOptions(RawFusionOptions()).ok());
  const auto field_of = [](auto mutate) {
    RawFusionOptions o;
    mutate(o);
    const absl::Status s = ValidateRawFusionOptions(o);
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
    return std::string(s.message());
  };
  const auto has = [](const std::string& message, const std::string& field) {
    return message.find(field) != std::string::npos;
  };
  EXPECT_TRUE(
      has(field_of([](auto& o) { o.tick_seconds = 0; }), "tick_seconds"));
  EXPECT_TRUE(
      has(field_of([](auto& o) { o.tick_seconds = kNan; }), "tick_seconds"));
  EXPECT_TRUE(has(field_of([](auto& o) { o.max_wait_seconds = -1; }),
                  "max_wait_seconds"));
  EXPECT_TRUE(has(field_of([](auto& o) { o.max_time_jump_seconds = kInf; }),
                  "max_time_jump_seconds"));
  EXPECT_TRUE(has(field_of([](auto& o) { o.min_sample_rate_hz = 50000; }),
                  "min_sample_rate_hz"));
  EXPECT_TRUE(
      has(field_of([](auto& o) { o.max_detections = 0; }), "max_detections"));
  EXPECT_TRUE(has(field_of([](auto& o) { o.max_pending_frames = 0; }),
                  "max_pending_frames"));
  EXPECT_TRUE(has(field_of([](auto& o) { o.proprio.closed_below = 70; }),
                  "proprio.closed_below"));
  EXPECT_TRUE(has(field_of([](auto& o) { o.proprio.force_range_n = 0; }),
                  "proprio.force_range_n"));
  EXPECT_TRUE(has(field_of([](auto& o) { o.proprio.moving_units = kNan; }),
                  "proprio.moving_units"));
  EXPECT_TRUE(has(field_of([](auto& o) { o.world.misses_to_no = 0; }),
                  "world.misses_to_no"));
  EXPECT_TRUE(has(field_of([](auto& o) { o.world.smoothing_gain = 0; }),
                  "world.smoothing_gain"));
  EXPECT_TRUE(has(field_of([](auto& o) { o.world.occlusion_radius_m = -1; }),
                  "world.occlusion_radius_m"));
  EXPECT_TRUE(has(field_of([](auto& o) { o.world.max_tracks = 0; }),
                  "world.max_tracks"));
  EXPECT_TRUE(has(field_of([](auto& o) { o.sound.mel_bands = 0; }), "sound"));
}

}  // namespace
}  // namespace wentwrong::fusion
