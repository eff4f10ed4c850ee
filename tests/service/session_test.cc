// Session: what it answers to every request, and what it refuses.
#include "service/session.h"

#include <cmath>
#include <limits>
#include <numeric>
#include <string>
#include <vector>

#include "engine/data/dataset.h"
#include "engine/detect/detector.h"
#include "engine/features/encoder.h"
#include "gmock/gmock.h"
#include "google/protobuf/util/message_differencer.h"
#include "gtest/gtest.h"
#include "tests/service/test_models.h"

namespace wentwrong::service {
namespace {

namespace fs = std::filesystem;
using ::google::protobuf::util::MessageDifferencer;
using ::testing::ElementsAre;
using ::testing::HasSubstr;
using wentwrong::testing::SampleEpisodes;
using wentwrong::testing::TestModelRoot;
using wentwrong::testing::TestModels;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

const Episode& Sample(const std::string& id) {
  for (const Episode& e : SampleEpisodes().episodes) {
    if (e.info.id() == id) return e;
  }
  ADD_FAILURE() << "no sample episode " << id;
  return SampleEpisodes().episodes[0];
}

v1::Start StartFor(const std::string& id) {
  v1::Start start;
  start.set_episode_id(id);
  return start;
}

std::unique_ptr<Session> NewSession(const v1::Start& start,
                                    const SessionOptions& options = {},
                                    SessionObserver* observer = nullptr) {
  absl::StatusOr<std::unique_ptr<Session>> s =
      Session::Create(start, TestModels(), options, observer);
  EXPECT_TRUE(s.ok()) << s.status();
  return s.ok() ? *std::move(s) : nullptr;
}

v1::EpisodeRequest Obs(uint64_t seq, const v1::Observation& o) {
  v1::EpisodeRequest r;
  r.set_seq(seq);
  *r.mutable_observation() = o;
  return r;
}

v1::EpisodeRequest Plan(uint64_t seq, v1::PlanEvent::Kind kind, double t) {
  v1::EpisodeRequest r;
  r.set_seq(seq);
  r.mutable_plan()->set_kind(kind);
  r.mutable_plan()->set_t(t);
  return r;
}

v1::EpisodeRequest End(uint64_t seq) {
  v1::EpisodeRequest r;
  r.set_seq(seq);
  r.mutable_end();
  return r;
}

std::vector<v1::EpisodeResponse> Handle(Session& s,
                                        const v1::EpisodeRequest& r) {
  std::vector<v1::EpisodeResponse> out;
  s.Handle(r, &out);
  return out;
}

// The single RequestError `r` gets, checked for its seq.
v1::RequestError Refused(Session& s, const v1::EpisodeRequest& r) {
  const std::vector<v1::EpisodeResponse> out = Handle(s, r);
  EXPECT_EQ(out.size(), 1u);
  if (out.size() != 1 || !out[0].has_error()) {
    ADD_FAILURE() << "seq " << r.seq() << " was not refused";
    return {};
  }
  EXPECT_EQ(out[0].seq(), r.seq());
  EXPECT_THAT(out[0].error().message(),
              HasSubstr("seq " + std::to_string(r.seq()) + ": "));
  return out[0].error();
}

TEST(TestModelsTest, ServeFourEnginesFromAModelSetVersion) {
  const auto models = TestModels();
  ASSERT_NE(models, nullptr);
  EXPECT_THAT(models->set.classes, ElementsAre("SAFE", "LOC", "DIS", "UNB"));
  std::vector<std::string> engines;
  for (const auto& e : models->set.engines) engines.push_back(e->name());
  EXPECT_THAT(engines, ElementsAre("lstm", "hmm", "crf-lbfgs", "crf-arow"));
  EXPECT_TRUE(fs::exists(TestModelRoot() / "default" / models->set.version /
                         "MANIFEST"));
  EXPECT_EQ(models->summary.name(), "default");
  EXPECT_EQ(models->summary.engines_size(), 4);
  EXPECT_EQ(models->summary.nominal_detector(), models->detector != nullptr);
  EXPECT_EQ(SampleEpisodes().episodes.size(), 9u);
}

TEST(SessionCreateTest, FillsSessionInfo) {
  v1::Start start = StartFor("ep-1");
  start.add_engines("hmm");
  start.add_engines("lstm");
  SessionOptions options;
  options.max_steps = 1234;
  auto s = NewSession(start, options);
  ASSERT_NE(s, nullptr);
  const v1::SessionInfo& info = s->info();
  EXPECT_EQ(info.episode_id(), "ep-1");
  EXPECT_EQ(info.model_set(), "default");
  EXPECT_EQ(info.model_version(), TestModels()->set.version);
  EXPECT_THAT(info.classes(), ElementsAre("SAFE", "LOC", "DIS", "UNB"));
  EXPECT_THAT(info.engines(), ElementsAre("hmm", "lstm"));
  EXPECT_EQ(info.max_steps(), 1234u);
  EXPECT_EQ(info.nominal_detector(), TestModels()->detector != nullptr);
  EXPECT_EQ(s->steps(), 0u);
  EXPECT_FALSE(s->ended());
  // No engines named: all of them, in the set's order.
  auto all = NewSession(StartFor("ep-2"));
  ASSERT_NE(all, nullptr);
  EXPECT_THAT(all->info().engines(),
              ElementsAre("lstm", "hmm", "crf-lbfgs", "crf-arow"));
}

TEST(SessionCreateTest, RefusesABadStart) {
  auto create = [](const v1::Start& start) {
    return Session::Create(start, TestModels(), {}).status();
  };
  absl::Status s = create(StartFor(""));
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("start.episode_id"));
  s = create(StartFor(std::string(257, 'x')));
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("257 bytes"));
  EXPECT_TRUE(create(StartFor(std::string(256, 'x'))).ok());

  v1::Start unknown = StartFor("e");
  unknown.add_engines("lstm");
  unknown.add_engines("svm");
  s = create(unknown);
  EXPECT_EQ(s.code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(s.message(), HasSubstr("\"svm\""));
  EXPECT_THAT(s.message(), HasSubstr("lstm, hmm, crf-lbfgs, crf-arow"));

  v1::Start twice = StartFor("e");
  twice.add_engines("hmm");
  twice.add_engines("hmm");
  s = create(twice);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("named twice"));
}

TEST(SessionTest, OneStepResultPerObservationInOrder) {
  const Episode& e = Sample("ep003-safe-push");
  v1::Start start = StartFor(e.info.id());
  start.mutable_options()->set_identify_at_end_only(true);
  auto s = NewSession(start);
  ASSERT_NE(s, nullptr);
  // The detector's score of each step, computed beside the session from
  // the same encoder and detector: the session reports it unchanged.
  const auto models = TestModels();
  ASSERT_NE(models->detector, nullptr);
  std::unique_ptr<EncoderState> encoder = models->encoder->NewState();
  std::unique_ptr<detect::DetectorState> detector =
      models->detector->NewState();
  std::vector<float> x(static_cast<size_t>(models->encoder->size()));
  uint64_t seq = 2;
  for (size_t i = 0; i < e.steps.size(); ++i) {
    const v1::Observation& observation = e.steps[i].observation();
    ASSERT_TRUE(encoder->Encode(observation, x.data()).ok()) << "step " << i;
    const double want_score =
        detector->Step(x.data(), observation.manipulation().action().type());
    const auto out = Handle(*s, Obs(seq, observation));
    ASSERT_EQ(out.size(), 1u) << "step " << i;
    ASSERT_TRUE(out[0].has_step()) << out[0].DebugString();
    EXPECT_EQ(out[0].seq(), seq);
    const v1::StepResult& r = out[0].step();
    EXPECT_EQ(r.step(), i);
    EXPECT_EQ(r.t(), e.steps[i].observation().t());
    ASSERT_EQ(r.engines_size(), 4);
    for (int k = 0; k < r.engines_size(); ++k) {
      EXPECT_EQ(r.engines(k).engine(), s->info().engines(k));
      ASSERT_EQ(r.engines(k).probabilities_size(), 4);
      const double sum =
          std::accumulate(r.engines(k).probabilities().begin(),
                          r.engines(k).probabilities().end(), 0.0);
      EXPECT_NEAR(sum, 1.0, 1e-4);
    }
    EXPECT_EQ(r.detector_score(), want_score) << "step " << i;
    ++seq;
  }
  EXPECT_EQ(s->steps(), e.steps.size());
  const auto out = Handle(*s, End(seq));
  ASSERT_EQ(out.size(), 1u);
  ASSERT_TRUE(out[0].has_identification());
  EXPECT_EQ(out[0].seq(), seq);
  EXPECT_EQ(out[0].identification().trigger(), v1::Identification::TRIGGER_END);
  EXPECT_EQ(out[0].identification().steps(), e.steps.size());
  EXPECT_EQ(out[0].identification().t(), e.steps.back().observation().t());
  EXPECT_TRUE(s->ended());
}

TEST(SessionTest, RefusesProtocolErrors) {
  auto s = NewSession(StartFor("e"));
  ASSERT_NE(s, nullptr);
  v1::EpisodeRequest start;
  start.set_seq(2);
  *start.mutable_start() = StartFor("e");
  v1::RequestError err = Refused(*s, start);
  EXPECT_EQ(err.code(),
            static_cast<int>(absl::StatusCode::kFailedPrecondition));
  EXPECT_EQ(err.field(), "start");

  v1::EpisodeRequest empty;
  empty.set_seq(3);
  err = Refused(*s, empty);
  EXPECT_EQ(err.code(), static_cast<int>(absl::StatusCode::kInvalidArgument));
  EXPECT_EQ(err.field(), "kind");

  ASSERT_EQ(Handle(*s, End(4)).size(), 1u);
  EXPECT_TRUE(s->ended());
  err = Refused(*s, Obs(5, Sample("ep001-safe-pick").steps[0].observation()));
  EXPECT_EQ(err.code(),
            static_cast<int>(absl::StatusCode::kFailedPrecondition));
  EXPECT_EQ(err.field(), "kind");
  err = Refused(*s, End(6));
  EXPECT_EQ(err.code(),
            static_cast<int>(absl::StatusCode::kFailedPrecondition));
}

TEST(SessionTest, EndWithoutStepsIsSafe) {
  auto s = NewSession(StartFor("e"));
  ASSERT_NE(s, nullptr);
  const auto out = Handle(*s, End(2));
  ASSERT_EQ(out.size(), 1u);
  ASSERT_TRUE(out[0].has_identification());
  const v1::Identification& id = out[0].identification();
  EXPECT_EQ(id.steps(), 0u);
  EXPECT_EQ(id.cause(), "SAFE");
  EXPECT_FALSE(id.unknown());
  ASSERT_EQ(id.verdicts_size(), 4);
  for (const v1::EngineVerdict& v : id.verdicts()) {
    EXPECT_EQ(v.cause(), "SAFE");
    EXPECT_FALSE(v.has_onset_step());
  }
}

// Observation refusals, each naming its field; `make` spoils a valid
// observation (the episode's step `step`, after steps 0..step-1).
struct BadObservation {
  std::string name;
  std::function<void(v1::Observation&)> make;
  int code;
  std::string field;
  std::string message;
};

class ObservationRefusalTest : public ::testing::TestWithParam<BadObservation> {
};

TEST_P(ObservationRefusalTest, RefusedWithFieldAndChangesNothing) {
  const BadObservation& bad = GetParam();
  const Episode& e = Sample("ep004-dis-pick");
  constexpr size_t kBadAt = 10;
  // The run with the refused request in the middle gives the same answers
  // to every other request as the run without it.
  v1::Start start = StartFor(e.info.id());
  start.mutable_options()->set_include_labels(true);
  SessionOptions options;
  options.max_objects = 8;
  auto clean = NewSession(start, options);
  auto spoilt = NewSession(start, options);
  ASSERT_NE(clean, nullptr);
  ASSERT_NE(spoilt, nullptr);
  uint64_t seq = 2;
  for (size_t i = 0; i < e.steps.size(); ++i, ++seq) {
    if (i == kBadAt) {
      v1::Observation o = e.steps[i].observation();
      bad.make(o);
      const v1::RequestError err = Refused(*spoilt, Obs(seq, o));
      EXPECT_EQ(err.code(), bad.code);
      EXPECT_EQ(err.field(), bad.field);
      EXPECT_THAT(err.message(), HasSubstr(bad.message));
      EXPECT_EQ(spoilt->steps(), kBadAt);
    }
    const auto a = Handle(*clean, Obs(seq, e.steps[i].observation()));
    const auto b = Handle(*spoilt, Obs(seq, e.steps[i].observation()));
    ASSERT_EQ(a.size(), b.size()) << "step " << i;
    for (size_t k = 0; k < a.size(); ++k) {
      EXPECT_TRUE(MessageDifferencer::Equals(a[k], b[k])) << "step " << i;
    }
  }
  const auto a = Handle(*clean, End(seq));
  const auto b = Handle(*spoilt, End(seq));
  ASSERT_EQ(a.size(), 1u);
  ASSERT_EQ(b.size(), 1u);
  EXPECT_TRUE(MessageDifferencer::Equals(a[0], b[0]));
}

INSTANTIATE_TEST_SUITE_P(
    Each, ObservationRefusalTest,
    ::testing::Values(
        BadObservation{
            "WrongKind",
            [](v1::Observation& o) {
              o.mutable_generic()->mutable_numeric()->insert({"x", 1.0});
            },
            3, "observation.manipulation", "is missing"},
        BadObservation{"TimeNaN", [](v1::Observation& o) { o.set_t(kNaN); }, 3,
                       "observation.t", "observation.t is nan"},
        BadObservation{"TimeNotAfter",
                       [](v1::Observation& o) { o.set_t(0.85); }, 3,
                       "observation.t",
                       "observation.t 0.85 is not after the previous step's "
                       "0.9"},
        BadObservation{"TimeEqual", [](v1::Observation& o) { o.set_t(0.9); }, 3,
                       "observation.t", "is not after"},
        BadObservation{"ForceInfinite",
                       [](v1::Observation& o) {
                         o.mutable_manipulation()->set_gripper_force(
                             std::numeric_limits<double>::infinity());
                       },
                       3, "observation.manipulation.gripper_force",
                       "gripper_force is inf"},
        BadObservation{"ObjectPositionNaN",
                       [](v1::Observation& o) {
                         o.mutable_manipulation()
                             ->mutable_objects(2)
                             ->mutable_position()
                             ->set_x(kNaN);
                       },
                       3, "observation.manipulation.objects[2].position.x",
                       "must be finite"},
        BadObservation{"LastOffsetNaN",
                       [](v1::Observation& o) {
                         auto* m = o.mutable_manipulation();
                         m->mutable_objects(m->objects_size() - 1)
                             ->mutable_offset()
                             ->set_z(kNaN);
                       },
                       3, "observation.manipulation.objects[4].offset.z",
                       "must be finite"},
        BadObservation{"TooManyObjects",
                       [](v1::Observation& o) {
                         auto* m = o.mutable_manipulation();
                         for (int i = 0; i < 4; ++i) {
                           v1::ObjectBelief* b = m->add_objects();
                           b->set_id("extra_" + std::to_string(i));
                         }
                       },
                       3, "observation.manipulation.objects",
                       "at most 8 are allowed (--max-objects)"},
        BadObservation{"DuplicateId",
                       [](v1::Observation& o) {
                         auto* m = o.mutable_manipulation();
                         m->mutable_objects(1)->set_id(m->objects(0).id());
                       },
                       3, "observation.manipulation.objects[1]",
                       "repeats the id"},
        BadObservation{"UnknownAction",
                       [](v1::Observation& o) {
                         o.mutable_manipulation()->mutable_action()->set_type(
                             static_cast<v1::ActionType>(42));
                       },
                       3, "observation.manipulation.action.type",
                       "not a known action"}),
    [](const ::testing::TestParamInfo<BadObservation>& info) {
      return info.param.name;
    });

TEST(SessionTest, RefusesBadPlanEventsAndChangesNothing) {
  const Episode& e = Sample("ep003-safe-push");
  auto s = NewSession(StartFor("e"));
  ASSERT_NE(s, nullptr);
  ASSERT_EQ(Handle(*s, Plan(2, v1::PlanEvent::KIND_ACTION_START, 1.0)).size(),
            0u);
  v1::RequestError err =
      Refused(*s, Plan(3, v1::PlanEvent::KIND_UNSPECIFIED, 2.0));
  EXPECT_EQ(err.code(), 3);
  EXPECT_EQ(err.field(), "plan.kind");
  err = Refused(*s, Plan(4, static_cast<v1::PlanEvent::Kind>(9), 2.0));
  EXPECT_EQ(err.field(), "plan.kind");
  err = Refused(*s, Plan(5, v1::PlanEvent::KIND_ACTION_END, 0.5));
  EXPECT_EQ(err.code(), 3);
  EXPECT_EQ(err.field(), "plan.t");
  EXPECT_THAT(err.message(), HasSubstr("plan.t 0.5 is before the previous"));
  err = Refused(*s, Plan(6, v1::PlanEvent::KIND_ACTION_END, kNaN));
  EXPECT_EQ(err.field(), "plan.t");
  v1::EpisodeRequest bad_action = Plan(7, v1::PlanEvent::KIND_ACTION_START, 2);
  bad_action.mutable_plan()->mutable_action()->set_type(
      static_cast<v1::ActionType>(17));
  err = Refused(*s, bad_action);
  EXPECT_EQ(err.field(), "plan.action.type");
  // A refused robot flag does not detect anything.
  err = Refused(*s, Plan(8, v1::PlanEvent::KIND_ANOMALY_DETECTED, 0.1));
  EXPECT_EQ(err.field(), "plan.t");
  const auto out = Handle(*s, Obs(9, e.steps[0].observation()));
  ASSERT_EQ(out.size(), 1u);
  EXPECT_FALSE(out[0].step().detected());
  // The same time as the previous plan event is fine.
  EXPECT_EQ(Handle(*s, Plan(10, v1::PlanEvent::KIND_ACTION_END, 1.0)).size(),
            0u);
}

TEST(SessionTest, MaxStepsIsResourceExhaustedAndEndStillIdentifies) {
  const Episode& e = Sample("ep001-safe-pick");
  SessionOptions options;
  options.max_steps = 5;
  auto s = NewSession(StartFor("e"), options);
  ASSERT_NE(s, nullptr);
  EXPECT_EQ(s->info().max_steps(), 5u);
  for (uint64_t i = 0; i < 5; ++i) {
    ASSERT_TRUE(Handle(*s, Obs(i + 2, e.steps[i].observation()))[0].has_step());
  }
  const v1::RequestError err = Refused(*s, Obs(7, e.steps[5].observation()));
  EXPECT_EQ(err.code(), static_cast<int>(absl::StatusCode::kResourceExhausted));
  EXPECT_EQ(err.field(), "observation");
  EXPECT_EQ(err.message(), "seq 7: max_steps 5 reached (--max-steps)");
  EXPECT_EQ(s->steps(), 5u);
  const auto out = Handle(*s, End(8));
  ASSERT_EQ(out.size(), 1u);
  EXPECT_EQ(out[0].identification().steps(), 5u);
}

// Counts what the session reports.
class CountingObserver : public SessionObserver {
 public:
  void OnStep(const std::vector<std::string>& engines,
              const std::vector<double>& seconds) override {
    ++steps;
    EXPECT_EQ(engines.size(), seconds.size());
  }
  void OnRefused(int code) override { refused.push_back(code); }
  void OnDetection(const v1::Detection& d) override { detections.push_back(d); }
  void OnIdentification(const v1::Identification& id,
                        const std::vector<double>& seconds) override {
    identifications.push_back(id.trigger());
    EXPECT_EQ(static_cast<int>(seconds.size()), id.verdicts_size());
  }
  int steps = 0;
  std::vector<int> refused;
  std::vector<v1::Detection> detections;
  std::vector<v1::Identification::Trigger> identifications;
};

// How RunFlagged takes a deferred identification (Session::TakeDeferred).
enum class Deferral { kNone, kTakenAtOnce, kLeftToHandle };

// Drives `e` with the robot's flag raised before step `flag_at` (and again
// later) and returns every answer.
std::vector<v1::EpisodeResponse> RunFlagged(const Episode& e, size_t flag_at,
                                            const v1::StartOptions& options,
                                            SessionObserver* observer,
                                            Deferral deferral = Deferral::kNone,
                                            int* deferred = nullptr) {
  v1::Start start = StartFor(e.info.id());
  *start.mutable_options() = options;
  auto s = NewSession(start, {}, observer);
  std::vector<v1::EpisodeResponse> out;
  if (s == nullptr) return out;
  s->set_defer_identification(deferral != Deferral::kNone);
  uint64_t seq = 2;
  for (size_t i = 0; i < e.steps.size(); ++i) {
    const double t = e.steps[i].observation().t();
    if (i == flag_at || i == flag_at + 20) {
      v1::EpisodeRequest flag =
          Plan(seq++, v1::PlanEvent::KIND_ANOMALY_DETECTED, t);
      flag.mutable_plan()->set_note("gripper slipped");
      s->Handle(flag, &out);
    }
    s->Handle(Obs(seq++, e.steps[i].observation()), &out);
    if (s->identification_deferred()) {
      if (deferred != nullptr) ++*deferred;
      // The StepResult is answered; the Identification is not yet.
      if (!out.empty() && out.back().has_identification()) return {};
      if (deferral == Deferral::kTakenAtOnce) s->TakeDeferred(&out);
    }
  }
  s->Handle(End(seq), &out);
  return out;
}

// The stream reactor makes a detection's identification on its work pool:
// the answers are the same as inline, whether taken at once or by the next
// Handle, and made once.
TEST(SessionTest, ADeferredIdentificationIsTheAnswerInlineHandlingGives) {
  const Episode& e = Sample("ep004-dis-pick");
  constexpr size_t kFlagAt = 12;
  const auto inline_answers = RunFlagged(e, kFlagAt, {}, nullptr);
  for (Deferral deferral : {Deferral::kTakenAtOnce, Deferral::kLeftToHandle}) {
    CountingObserver observer;
    int deferred = 0;
    const auto out = RunFlagged(e, kFlagAt, {}, &observer, deferral, &deferred);
    EXPECT_EQ(deferred, 1);
    ASSERT_EQ(out.size(), inline_answers.size());
    for (size_t i = 0; i < out.size(); ++i) {
      ASSERT_TRUE(MessageDifferencer::Equals(out[i], inline_answers[i]))
          << "answer " << i << ":\n"
          << out[i].DebugString() << "inline:\n"
          << inline_answers[i].DebugString();
    }
    EXPECT_THAT(observer.identifications,
                ElementsAre(v1::Identification::TRIGGER_DETECTION,
                            v1::Identification::TRIGGER_END));
  }
}

TEST(SessionTest, TheRobotsFlagDetectsOnceRightAfterItsStep) {
  const Episode& e = Sample("ep004-dis-pick");
  constexpr size_t kFlagAt = 12;
  CountingObserver observer;
  const auto out = RunFlagged(e, kFlagAt, {}, &observer);
  // Every step, then the detection's identification right after step 40,
  // then End's.
  ASSERT_EQ(out.size(), e.steps.size() + 2);
  size_t k = 0;
  for (size_t i = 0; i < e.steps.size(); ++i, ++k) {
    ASSERT_TRUE(out[k].has_step()) << k;
    EXPECT_EQ(out[k].step().step(), i);
    EXPECT_EQ(out[k].step().detected(), i >= kFlagAt) << i;
    if (i == kFlagAt) {
      ++k;
      ASSERT_TRUE(out[k].has_identification());
      EXPECT_EQ(out[k].seq(), out[k - 1].seq());
      const v1::Identification& id = out[k].identification();
      EXPECT_EQ(id.trigger(), v1::Identification::TRIGGER_DETECTION);
      EXPECT_EQ(id.steps(), kFlagAt + 1);
      ASSERT_TRUE(id.has_detection());
      EXPECT_EQ(id.detection().source(), v1::Detection::SOURCE_ROBOT);
      EXPECT_EQ(id.detection().step(), kFlagAt);
      EXPECT_EQ(id.detection().reason(), "gripper slipped");
      ASSERT_GE(id.evidence_size(), 1);
      EXPECT_EQ(id.evidence(0).kind(), v1::Evidence::KIND_ROBOT);
    }
  }
  ASSERT_TRUE(out.back().has_identification());
  EXPECT_EQ(out.back().identification().trigger(),
            v1::Identification::TRIGGER_END);
  EXPECT_EQ(out.back().identification().detection().step(), kFlagAt);
  EXPECT_EQ(observer.steps, static_cast<int>(e.steps.size()));
  ASSERT_EQ(observer.detections.size(), 1u);
  EXPECT_THAT(observer.identifications,
              ElementsAre(v1::Identification::TRIGGER_DETECTION,
                          v1::Identification::TRIGGER_END));
  EXPECT_TRUE(observer.refused.empty());
}

TEST(SessionTest, IdentifyAtEndOnlyAndIgnoringTheRobot) {
  const Episode& e = Sample("ep004-dis-pick");
  v1::StartOptions at_end;
  at_end.set_identify_at_end_only(true);
  auto out = RunFlagged(e, 12, at_end, nullptr);
  ASSERT_EQ(out.size(), e.steps.size() + 1);
  EXPECT_TRUE(out[12].step().detected());
  ASSERT_TRUE(out.back().identification().has_detection());
  EXPECT_EQ(out.back().identification().detection().step(), 12u);

  v1::StartOptions ignore;
  ignore.set_ignore_robot_detection(true);
  ignore.set_identify_at_end_only(true);
  out = RunFlagged(e, 12, ignore, nullptr);
  ASSERT_EQ(out.size(), e.steps.size() + 1);
  // Another source may still fire; the robot's flag does not count.
  EXPECT_FALSE(out.back().identification().has_detection() &&
               out.back().identification().detection().source() ==
                   v1::Detection::SOURCE_ROBOT);
  EXPECT_FALSE(out[12].step().detected() &&
               !out.back().identification().has_detection());
}

TEST(SessionTest, ObserverHearsOfRefusals) {
  CountingObserver observer;
  auto s = NewSession(StartFor("e"), {}, &observer);
  ASSERT_NE(s, nullptr);
  v1::EpisodeRequest empty;
  Handle(*s, empty);
  v1::Observation o = Sample("ep001-safe-pick").steps[0].observation();
  o.set_t(kNaN);
  Handle(*s, Obs(3, o));
  EXPECT_THAT(observer.refused, ElementsAre(3, 3));
  EXPECT_EQ(observer.steps, 0);
}

}  // namespace
}  // namespace wentwrong::service
