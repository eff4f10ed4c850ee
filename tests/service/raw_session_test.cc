// Raw samples in a session: a simulated episode's raw streams fused and
// stepped, every kind of bad raw input refused, plan events applied to the
// ticks by time, fused and raw observations mixed, and Identify with raw
// samples equal to the stream.
#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "gmock/gmock.h"
#include "google/protobuf/util/message_differencer.h"
#include "gtest/gtest.h"
#include "service/session.h"
#include "tests/service/raw_test_util.h"
#include "tests/service/test_models.h"

namespace wentwrong::service {
namespace {

using ::google::protobuf::util::MessageDifferencer;
using ::testing::HasSubstr;
using ::testing::StartsWith;
using wentwrong::testing::RawEpisode;
using wentwrong::testing::RawEpisodes;
using wentwrong::testing::RawRecorder;
using wentwrong::testing::RawStream;
using wentwrong::testing::TestModels;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

std::unique_ptr<Session> NewSession(SessionObserver* observer,
                                    const SessionOptions& options = {}) {
  v1::Start start;
  start.set_episode_id("raw");
  absl::StatusOr<std::unique_ptr<Session>> s =
      Session::Create(start, TestModels(), options, observer);
  EXPECT_TRUE(s.ok()) << s.status();
  return s.ok() ? *std::move(s) : nullptr;
}

std::vector<v1::EpisodeResponse> Handle(Session& s,
                                        const v1::EpisodeRequest& r) {
  std::vector<v1::EpisodeResponse> out;
  s.Handle(r, &out);
  return out;
}

v1::EpisodeRequest Raw(uint64_t seq, const v1::RawSample& sample) {
  v1::EpisodeRequest r;
  r.set_seq(seq);
  *r.mutable_raw() = sample;
  return r;
}

v1::RawSample Audio(double t, uint32_t rate = 16000, size_t bytes = 2048) {
  v1::RawSample s;
  s.set_t(t);
  s.mutable_audio()->set_sample_rate_hz(rate);
  s.mutable_audio()->set_channels(1);
  s.mutable_audio()->set_pcm16(std::string(bytes, '\0'));
  return s;
}

v1::RawSample Gripper(double t, double finger = 100, double force = 0) {
  v1::RawSample s;
  s.set_t(t);
  s.mutable_gripper()->set_finger_position(finger);
  s.mutable_gripper()->set_force_n(force);
  s.mutable_gripper()->mutable_position()->set_z(0.3);
  return s;
}

v1::RawSample Laser(double t, double d = 0.5) {
  v1::RawSample s;
  s.set_t(t);
  s.mutable_laser()->set_distance_m(d);
  return s;
}

v1::RawSample Objects(double t, double x = 0.5) {
  v1::RawSample s;
  s.set_t(t);
  v1::ObjectDetections* f = s.mutable_objects();
  f->mutable_camera_position()->set_z(1.0);
  v1::ObjectDetection* d = f->add_detections();
  d->set_source(v1::ObjectDetection::SOURCE_TEMPLATE);
  d->set_id("block_a");
  d->set_type("block");
  d->mutable_position()->set_x(x);
  d->mutable_position()->set_z(0.025);
  d->mutable_size()->set_x(0.05);
  d->mutable_size()->set_y(0.05);
  d->mutable_size()->set_z(0.05);
  d->set_confidence(0.9);
  return s;
}

v1::EpisodeRequest Plan(uint64_t seq, v1::PlanEvent::Kind kind, double t,
                        v1::ActionType type = v1::ACTION_TYPE_UNSPECIFIED) {
  v1::EpisodeRequest r;
  r.set_seq(seq);
  r.mutable_plan()->set_kind(kind);
  r.mutable_plan()->set_t(t);
  r.mutable_plan()->mutable_action()->set_type(type);
  if (type != v1::ACTION_TYPE_UNSPECIFIED) {
    r.mutable_plan()->mutable_action()->set_phase(1);
    r.mutable_plan()->mutable_action()->set_target("block_a");
  }
  return r;
}

v1::EpisodeRequest End(uint64_t seq) {
  v1::EpisodeRequest r;
  r.set_seq(seq);
  r.mutable_end();
  return r;
}

std::vector<v1::EpisodeResponse> Steps(
    const std::vector<v1::EpisodeResponse>& all) {
  std::vector<v1::EpisodeResponse> steps;
  for (const v1::EpisodeResponse& r : all) {
    if (r.has_step()) steps.push_back(r);
  }
  return steps;
}

// Gripper readings every 20 ms from `from` to `to` (exclusive), seq from
// `*seq` on.
std::vector<v1::EpisodeResponse> GripperRun(Session& s, double from, double to,
                                            uint64_t* seq) {
  std::vector<v1::EpisodeResponse> out;
  for (double t = from; t < to - 1e-9; t += 0.02) {
    for (v1::EpisodeResponse& r : Handle(s, Raw((*seq)++, Gripper(t)))) {
      out.push_back(std::move(r));
    }
  }
  return out;
}

TEST(RawSessionTest, SimulatedEpisodesAreFusedSteppedAndIdentifiedAtEnd) {
  ASSERT_EQ(RawEpisodes().size(), 3u);
  for (const RawEpisode& e : RawEpisodes()) {
    SCOPED_TRACE(e.episode.info.id());
    RawRecorder recorder;
    std::unique_ptr<Session> session = NewSession(&recorder);
    ASSERT_NE(session, nullptr);
    const std::vector<v1::EpisodeRequest> requests = RawStream(e);
    std::vector<v1::EpisodeResponse> all;
    for (size_t i = 1; i < requests.size(); ++i) {
      for (v1::EpisodeResponse& r : Handle(*session, requests[i])) {
        EXPECT_FALSE(r.has_error()) << r.error().message();
        // Steps answer the raw sample that closed their tick, or End.
        const v1::EpisodeRequest& asked = requests.at(r.seq() - 1);
        if (r.has_step()) {
          EXPECT_TRUE(asked.has_raw() || asked.has_end());
        }
        all.push_back(std::move(r));
      }
    }
    const size_t recorded = e.episode.steps.size();
    const std::vector<v1::EpisodeResponse> steps = Steps(all);
    EXPECT_GE(steps.size() + 1, recorded);
    EXPECT_LE(steps.size(), recorded + 1);
    for (size_t k = 1; k < steps.size(); ++k) {
      EXPECT_GT(steps[k].step().t(), steps[k - 1].step().t());
      EXPECT_EQ(steps[k].step().step(), k);
    }
    ASSERT_FALSE(all.empty());
    ASSERT_TRUE(all.back().has_identification());
    EXPECT_EQ(all.back().seq(), requests.back().seq());
    EXPECT_EQ(all.back().identification().trigger(),
              v1::Identification::TRIGGER_END);
    EXPECT_EQ(all.back().identification().verdicts_size(), 4);
    EXPECT_EQ(session->steps(), steps.size());

    // Each tick got the plan's action as of its own time: the recorded
    // action of the step at that time.
    ASSERT_EQ(recorder.stepped.size(), steps.size());
    size_t paired = 0;
    for (const v1::Observation& tick : recorder.stepped) {
      for (const v1::EpisodeStep& step : e.episode.steps) {
        if (std::fabs(step.observation().t() - tick.t()) > 1e-6) continue;
        ++paired;
        EXPECT_TRUE(MessageDifferencer::Equals(
            tick.manipulation().action(),
            step.observation().manipulation().action()))
            << "t " << tick.t();
      }
    }
    EXPECT_GE(paired + 1, recorded);

    // The fusion's counters reach the observer.
    for (int i = 0; i < fusion::kNumRawSensors; ++i) {
      EXPECT_GT(recorder.total.fusion.accepted[i], 0u) << i;
      EXPECT_EQ(recorder.total.fusion.refused[i], 0u) << i;
    }
    EXPECT_EQ(recorder.total.fusion.ticks, steps.size());
    EXPECT_EQ(recorder.total.dropped_ticks, 0u);
    EXPECT_TRUE(recorder.refused.empty());
  }
}

struct BadRaw {
  std::string name;
  v1::RawSample sample;
  absl::StatusCode code;
  std::string field;
};

class RawRefusalTest : public ::testing::TestWithParam<BadRaw> {};

TEST_P(RawRefusalTest, RefusedWithFieldCountedAndTheSessionGoesOn) {
  const BadRaw& bad = GetParam();
  RawRecorder recorder;
  std::unique_ptr<Session> session = NewSession(&recorder);
  ASSERT_NE(session, nullptr);
  uint64_t seq = 2;
  EXPECT_TRUE(Handle(*session, Raw(seq++, Audio(0.0))).empty());
  EXPECT_TRUE(Handle(*session, Raw(seq++, Gripper(0.01))).empty());
  EXPECT_TRUE(Handle(*session, Raw(seq++, Objects(0.02))).empty());

  const uint64_t bad_seq = seq++;
  const std::vector<v1::EpisodeResponse> refused =
      Handle(*session, Raw(bad_seq, bad.sample));
  ASSERT_EQ(refused.size(), 1u);
  EXPECT_EQ(refused[0].seq(), bad_seq);
  ASSERT_TRUE(refused[0].has_error());
  EXPECT_EQ(refused[0].error().code(), static_cast<int>(bad.code));
  EXPECT_EQ(refused[0].error().field(), bad.field);
  EXPECT_THAT(refused[0].error().message(),
              StartsWith("seq " + std::to_string(bad_seq) + ": "));
  EXPECT_EQ(recorder.refused, std::vector<int>{static_cast<int>(bad.code)});

  // The session goes on: more samples close ticks, End identifies.
  const std::vector<v1::EpisodeResponse> more =
      GripperRun(*session, 0.03, 1.0, &seq);
  EXPECT_GE(Steps(more).size(), 5u);
  for (const v1::EpisodeResponse& r : more) EXPECT_FALSE(r.has_error());
  const std::vector<v1::EpisodeResponse> end = Handle(*session, End(seq));
  ASSERT_FALSE(end.empty());
  EXPECT_TRUE(end.back().has_identification());
  session.reset();
  uint64_t refused_samples = recorder.total.fusion.refused_no_kind;
  for (int i = 0; i < fusion::kNumRawSensors; ++i) {
    refused_samples += recorder.total.fusion.refused[i];
  }
  EXPECT_EQ(refused_samples, 1u);
}

std::vector<BadRaw> BadRaws() {
  std::vector<BadRaw> cases;
  const auto add = [&](std::string name, v1::RawSample s, absl::StatusCode code,
                       std::string field) {
    cases.push_back({std::move(name), std::move(s), code, std::move(field)});
  };
  add("RateOutOfRange", Audio(0.2, 1000), absl::StatusCode::kInvalidArgument,
      "raw.audio.sample_rate_hz");
  add("RateChanged", Audio(0.2, 8000), absl::StatusCode::kInvalidArgument,
      "raw.audio.sample_rate_hz");
  add("OddPcmBytes", Audio(0.2, 16000, 1023),
      absl::StatusCode::kInvalidArgument, "raw.audio.pcm16");
  add("OversizeChunk", Audio(0.2, 16000, 70000),
      absl::StatusCode::kResourceExhausted, "raw.audio.pcm16");
  v1::RawSample nan_pose = Objects(0.2);
  nan_pose.mutable_objects()->mutable_detections(0)->mutable_position()->set_y(
      kNaN);
  add("NaNPose", nan_pose, absl::StatusCode::kInvalidArgument,
      "raw.objects.detections[0].position.y");
  add("NaNForce", Gripper(0.2, 50, kNaN), absl::StatusCode::kInvalidArgument,
      "raw.gripper.force_n");
  add("TimeGoingBack", Gripper(0.005), absl::StatusCode::kOutOfRange, "raw.t");
  add("TimeJump", Laser(60.0), absl::StatusCode::kOutOfRange, "raw.t");
  return cases;
}

INSTANTIATE_TEST_SUITE_P(Each, RawRefusalTest, ::testing::ValuesIn(BadRaws()),
                         [](const ::testing::TestParamInfo<BadRaw>& info) {
                           return info.param.name;
                         });

TEST(RawSessionTest, RawSamplesNeedAManipulationModelSet) {
  // The test models are manipulation/v1: a raw sample is taken. (The
  // refusal for generic sets is in generic_stream_test.)
  std::unique_ptr<Session> session = NewSession(nullptr);
  ASSERT_NE(session, nullptr);
  EXPECT_TRUE(Handle(*session, Raw(2, Gripper(0.0))).empty());
}

TEST(RawSessionTest, PlanEventsApplyToTheTicksAtOrAfterTheirTime) {
  RawRecorder recorder;
  SessionOptions options;
  options.max_plan_events = 3;
  std::unique_ptr<Session> session = NewSession(&recorder, options);
  ASSERT_NE(session, nullptr);
  uint64_t seq = 2;
  GripperRun(*session, 0.0, 0.3, &seq);
  // Sent early (ticks up to ~0 closed): ACTION_START at 1.0 waits for the
  // ticks before it.
  EXPECT_TRUE(Handle(*session, Plan(seq++, v1::PlanEvent::KIND_ACTION_START,
                                    1.0, v1::ACTION_TYPE_PICK_UP))
                  .empty());
  GripperRun(*session, 0.3, 2.0, &seq);
  // Sent late (ticks up to ~1.6 closed): ACTION_END at 1.2 applies from the
  // oldest open tick on.
  const double open_before_end = recorder.stepped.back().t() + 0.1;
  EXPECT_TRUE(Handle(*session, Plan(seq++, v1::PlanEvent::KIND_ACTION_END, 1.2))
                  .empty());
  GripperRun(*session, 2.0, 2.5, &seq);
  EXPECT_TRUE(Handle(*session, Plan(seq++, v1::PlanEvent::KIND_ACTION_START,
                                    2.5, v1::ACTION_TYPE_PUSH))
                  .empty());
  // max_plan_events 3: the fourth is refused and waits for nothing.
  const std::vector<v1::EpisodeResponse> over =
      Handle(*session, Plan(seq, v1::PlanEvent::KIND_ACTION_END, 2.6));
  ASSERT_EQ(over.size(), 1u);
  EXPECT_EQ(over[0].error().code(),
            static_cast<int>(absl::StatusCode::kResourceExhausted));
  EXPECT_EQ(over[0].error().field(), "plan");
  ++seq;
  Handle(*session, End(seq));

  ASSERT_GE(recorder.stepped.size(), 24u);
  for (const v1::Observation& o : recorder.stepped) {
    const v1::ActionType type = o.manipulation().action().type();
    const double t = o.t();
    if (t < 1.0 - 1e-6) {
      EXPECT_EQ(type, v1::ACTION_TYPE_UNSPECIFIED) << t;
    } else if (t < open_before_end - 1e-6) {
      EXPECT_EQ(type, v1::ACTION_TYPE_PICK_UP) << t;
    } else if (t < 2.5 - 1e-6) {
      EXPECT_EQ(type, v1::ACTION_TYPE_UNSPECIFIED) << t;
    } else {
      EXPECT_EQ(type, v1::ACTION_TYPE_PUSH) << t;
    }
  }
  // The tick at 1.0 exactly has the action that starts then.
  bool saw_one = false;
  for (const v1::Observation& o : recorder.stepped) {
    if (std::fabs(o.t() - 1.0) < 1e-6) {
      saw_one = true;
      EXPECT_EQ(o.manipulation().action().type(), v1::ACTION_TYPE_PICK_UP);
    }
  }
  EXPECT_TRUE(saw_one);
}

TEST(RawSessionTest, FusedAndRawObservationsMixWithIncreasingTimes) {
  RawRecorder recorder;
  std::unique_ptr<Session> session = NewSession(&recorder);
  ASSERT_NE(session, nullptr);
  const Episode& recorded = RawEpisodes()[0].episode;
  uint64_t seq = 2;
  // Fused observations up to t = 0.5.
  for (const v1::EpisodeStep& step : recorded.steps) {
    if (step.observation().t() > 0.5 + 1e-6) break;
    v1::EpisodeRequest r;
    r.set_seq(seq++);
    *r.mutable_observation() = step.observation();
    const std::vector<v1::EpisodeResponse> out = Handle(*session, r);
    ASSERT_FALSE(out.empty());
    EXPECT_TRUE(out[0].has_step());
  }
  const uint32_t fused_steps = session->steps();
  ASSERT_EQ(fused_steps, 6u);
  // Raw samples from 0: the ticks up to 0.5 are dropped, later ones step.
  const std::vector<v1::EpisodeResponse> raw =
      GripperRun(*session, 0.0, 1.5, &seq);
  for (const v1::EpisodeResponse& r : raw) EXPECT_FALSE(r.has_error());
  const std::vector<v1::EpisodeResponse> raw_steps = Steps(raw);
  ASSERT_FALSE(raw_steps.empty());
  EXPECT_GT(raw_steps.front().step().t(), 0.5 + 1e-6);
  EXPECT_EQ(raw_steps.front().step().step(), fused_steps);
  // A fused observation not after the last raw tick is refused.
  v1::EpisodeRequest late;
  late.set_seq(seq++);
  *late.mutable_observation() = recorded.steps.at(7).observation();
  const std::vector<v1::EpisodeResponse> refused = Handle(*session, late);
  ASSERT_EQ(refused.size(), 1u);
  EXPECT_EQ(refused[0].error().field(), "observation.t");
  // One after it steps between the raw ticks.
  v1::EpisodeRequest ahead;
  ahead.set_seq(seq++);
  *ahead.mutable_observation() = recorded.steps.at(7).observation();
  const double ahead_t = raw_steps.back().step().t() + 0.05;
  ahead.mutable_observation()->set_t(ahead_t);
  const std::vector<v1::EpisodeResponse> stepped = Handle(*session, ahead);
  ASSERT_EQ(stepped.size(), 1u);
  EXPECT_TRUE(stepped[0].has_step());
  const std::vector<v1::EpisodeResponse> end = Handle(*session, End(seq));
  ASSERT_FALSE(end.empty());
  EXPECT_TRUE(end.back().has_identification());
  for (size_t k = 1; k < recorder.stepped.size(); ++k) {
    EXPECT_GT(recorder.stepped[k].t(), recorder.stepped[k - 1].t());
  }
  session.reset();
  // The ticks at 0, 0.1, ..., 0.5; the one after `ahead` is after it.
  EXPECT_EQ(recorder.total.dropped_ticks, 6u);
}

TEST(RawSessionTest, IdentifyWithRawSamplesEqualsTheStream) {
  const RawEpisode& e = RawEpisodes()[1];
  const std::vector<v1::EpisodeRequest> stream = RawStream(e);
  v1::IdentifyRequest request;
  request.set_include_steps(true);
  *request.mutable_start() = stream[0].start();
  for (const v1::EpisodeRequest& r : stream) {
    if (r.has_raw()) *request.add_raw_samples() = r.raw();
    if (r.has_plan()) *request.add_plan_events() = r.plan();
  }
  // The expansion is the client's stream, seq for seq.
  const std::vector<v1::EpisodeRequest> expanded =
      ExpandIdentifyRequest(request);
  ASSERT_EQ(expanded.size(), stream.size());
  for (size_t i = 0; i < stream.size(); ++i) {
    ASSERT_TRUE(MessageDifferencer::Equals(expanded[i], stream[i])) << i;
  }
  absl::StatusOr<v1::IdentifyResponse> identified =
      RunIdentify(request, TestModels(), SessionOptions());
  ASSERT_TRUE(identified.ok()) << identified.status();
  EXPECT_EQ(identified->errors_size(), 0);

  std::unique_ptr<Session> session = NewSession(nullptr);
  ASSERT_NE(session, nullptr);
  std::vector<v1::StepResult> steps;
  std::vector<v1::Identification> ids;
  for (size_t i = 1; i < stream.size(); ++i) {
    for (v1::EpisodeResponse& r : Handle(*session, stream[i])) {
      if (r.has_step()) steps.push_back(r.step());
      if (r.has_identification()) ids.push_back(r.identification());
    }
  }
  ASSERT_EQ(identified->steps_size(), static_cast<int>(steps.size()));
  for (size_t k = 0; k < steps.size(); ++k) {
    EXPECT_TRUE(MessageDifferencer::Equals(identified->steps(k), steps[k]));
  }
  ASSERT_EQ(identified->identifications_size(), static_cast<int>(ids.size()));
  for (size_t k = 0; k < ids.size(); ++k) {
    EXPECT_TRUE(
        MessageDifferencer::Equals(identified->identifications(k), ids[k]));
  }
}

TEST(ExpandIdentifyRequestTest, MergesRawSamplesByTimeAfterObservations) {
  v1::IdentifyRequest request;
  request.mutable_start()->set_episode_id("merge");
  request.add_observations()->set_t(0.1);
  request.add_observations()->set_t(0.2);
  request.add_plan_events()->set_t(0.1);
  *request.add_raw_samples() = Gripper(0.05);
  *request.add_raw_samples() = Gripper(0.1);
  *request.add_raw_samples() = Laser(0.15);
  const std::vector<v1::EpisodeRequest> out = ExpandIdentifyRequest(request);
  std::string kinds;
  for (const v1::EpisodeRequest& r : out) {
    kinds += r.has_start()         ? 'S'
             : r.has_plan()        ? 'P'
             : r.has_observation() ? 'O'
             : r.has_raw()         ? 'R'
                                   : 'E';
  }
  EXPECT_EQ(kinds, "SRPORROE");
  for (size_t i = 0; i < out.size(); ++i) EXPECT_EQ(out[i].seq(), i + 1);
}

}  // namespace
}  // namespace wentwrong::service
