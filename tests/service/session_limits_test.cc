// What a client's strings may take from a session: every string field is
// refused past its limit with the field named and a bounded quote, what a
// session keeps is bounded in bytes, and the largest Identification (every
// field at its limit) fits what a default gRPC client accepts.
#include <cmath>
#include <functional>
#include <limits>
#include <string>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "service/session.h"
#include "service/session_identify.h"
#include "service/session_validate.h"
#include "tests/service/test_models.h"

namespace wentwrong::service {
namespace {

using ::testing::HasSubstr;
using wentwrong::testing::SampleEpisodes;
using wentwrong::testing::TestModels;

// Errors quote a bounded prefix: no message grows with what was sent.
constexpr size_t kMaxMessageBytes = 400;

v1::Start StartFor(const std::string& id) {
  v1::Start start;
  start.set_episode_id(id);
  return start;
}

std::unique_ptr<Session> NewSession(const SessionOptions& options = {},
                                    const v1::Start& start = StartFor("e")) {
  absl::StatusOr<std::unique_ptr<Session>> s =
      Session::Create(start, TestModels(), options);
  EXPECT_TRUE(s.ok()) << s.status();
  return s.ok() ? *std::move(s) : nullptr;
}

// The first observation of sample episode 0 at time t.
v1::Observation BaseObservation(double t) {
  v1::Observation o = SampleEpisodes().episodes.at(0).steps.at(0).observation();
  o.set_t(t);
  return o;
}

v1::EpisodeRequest Obs(uint64_t seq, const v1::Observation& o) {
  v1::EpisodeRequest r;
  r.set_seq(seq);
  *r.mutable_observation() = o;
  return r;
}

v1::EpisodeRequest PlanRequest(uint64_t seq, const v1::PlanEvent& event) {
  v1::EpisodeRequest r;
  r.set_seq(seq);
  *r.mutable_plan() = event;
  return r;
}

// The one answer of a request, expected to be a RequestError.
v1::RequestError OnlyError(Session& session, const v1::EpisodeRequest& r) {
  std::vector<v1::EpisodeResponse> out;
  session.Handle(r, &out);
  EXPECT_EQ(out.size(), 1u);
  if (out.size() != 1 || !out[0].has_error()) {
    ADD_FAILURE() << "no RequestError for seq " << r.seq();
    return {};
  }
  return out[0].error();
}

struct StringCase {
  std::string field;
  // Sets the field of an observation (or a plan event) to `value`.
  std::function<void(v1::Observation&, std::string)> observation;
  std::function<void(v1::PlanEvent&, std::string)> plan;
  bool note = false;  // limited by max_note_bytes, not max_id_bytes
};

std::vector<StringCase> StringCases() {
  const std::string p = "observation.manipulation.";
  return {
      {p + "action.target",
       [](v1::Observation& o, std::string v) {
         o.mutable_manipulation()->mutable_action()->set_type(
             v1::ACTION_TYPE_PICK_UP);
         o.mutable_manipulation()->mutable_action()->set_target(std::move(v));
       },
       nullptr, false},
      {p + "action.support",
       [](v1::Observation& o, std::string v) {
         o.mutable_manipulation()->mutable_action()->set_type(
             v1::ACTION_TYPE_PUT_DOWN_ON);
         o.mutable_manipulation()->mutable_action()->set_support(std::move(v));
       },
       nullptr, false},
      {p + "objects[0].id",
       [](v1::Observation& o, std::string v) {
         o.mutable_manipulation()->mutable_objects(0)->set_id(std::move(v));
       },
       nullptr, false},
      {p + "objects[0].type",
       [](v1::Observation& o, std::string v) {
         o.mutable_manipulation()->mutable_objects(0)->set_type(std::move(v));
       },
       nullptr, false},
      {p + "objects[0].on",
       [](v1::Observation& o, std::string v) {
         o.mutable_manipulation()->mutable_objects(0)->set_on(std::move(v));
       },
       nullptr, false},
      {"plan.action.target", nullptr,
       [](v1::PlanEvent& e, std::string v) {
         e.mutable_action()->set_target(std::move(v));
       },
       false},
      {"plan.action.support", nullptr,
       [](v1::PlanEvent& e, std::string v) {
         e.mutable_action()->set_support(std::move(v));
       },
       false},
      {"plan.note", nullptr,
       [](v1::PlanEvent& e, std::string v) { e.set_note(std::move(v)); }, true},
  };
}

TEST(SessionLimitsTest, EveryStringFieldIsRefusedPastItsLimitNamingIt) {
  SessionOptions options;
  options.max_id_bytes = 32;
  options.max_note_bytes = 64;
  for (const StringCase& c : StringCases()) {
    SCOPED_TRACE(c.field);
    std::unique_ptr<Session> session = NewSession(options);
    ASSERT_NE(session, nullptr);
    const size_t limit = c.note ? options.max_note_bytes : options.max_id_bytes;
    // A megabyte: refused, named, quoted in a bounded message.
    const std::string huge(1 << 20, 'x');
    v1::EpisodeRequest request;
    if (c.observation) {
      v1::Observation o = BaseObservation(0);
      c.observation(o, huge);
      request = Obs(2, o);
    } else {
      v1::PlanEvent e;
      e.set_kind(v1::PlanEvent::KIND_ACTION_START);
      e.mutable_action()->set_type(v1::ACTION_TYPE_PUT_DOWN_ON);
      c.plan(e, huge);
      request = PlanRequest(2, e);
    }
    const v1::RequestError error = OnlyError(*session, request);
    EXPECT_EQ(error.code(),
              static_cast<int>(absl::StatusCode::kInvalidArgument));
    EXPECT_EQ(error.field(), c.field);
    EXPECT_THAT(error.message(), HasSubstr("1048576 bytes"));
    EXPECT_THAT(error.message(),
                HasSubstr(c.note ? "--max-note-bytes" : "--max-id-bytes"));
    EXPECT_LE(error.message().size(), kMaxMessageBytes);
    // At the limit: taken.
    std::vector<v1::EpisodeResponse> out;
    if (c.observation) {
      v1::Observation o = BaseObservation(0);
      c.observation(o, std::string(limit, 'y'));
      session->Handle(Obs(3, o), &out);
      ASSERT_FALSE(out.empty());
      EXPECT_TRUE(out[0].has_step()) << out[0].DebugString();
    } else {
      v1::PlanEvent e;
      e.set_kind(v1::PlanEvent::KIND_ACTION_START);
      e.mutable_action()->set_type(v1::ACTION_TYPE_PUT_DOWN_ON);
      c.plan(e, std::string(limit, 'y'));
      session->Handle(PlanRequest(3, e), &out);
      EXPECT_TRUE(out.empty()) << out[0].DebugString();
    }
  }
}

TEST(SessionLimitsTest, AnObjectIdRepeatedIsEchoedAsABoundedPrefix) {
  SessionOptions options;
  options.max_id_bytes = kMaxIdBytesLimit;
  std::unique_ptr<Session> session = NewSession(options);
  ASSERT_NE(session, nullptr);
  v1::Observation o = BaseObservation(0);
  v1::ManipulationObservation* m = o.mutable_manipulation();
  ASSERT_GE(m->objects_size(), 1);
  m->mutable_objects(0)->set_id(std::string(kMaxIdBytesLimit, 'z'));
  *m->add_objects() = m->objects(0);
  const v1::RequestError error = OnlyError(*session, Obs(2, o));
  EXPECT_THAT(error.message(), HasSubstr("repeats the id"));
  EXPECT_THAT(error.message(), HasSubstr("(16384 bytes)"));
  EXPECT_LE(error.message().size(), kMaxMessageBytes);
}

TEST(SessionLimitsTest, GenericNamesAndCategoriesAreLimited) {
  // The generic checks run before the encoder's: a session on a
  // manipulation set refuses the kind first, so check them directly.
  SessionOptions options;
  options.max_id_bytes = 16;
  session_internal::StreamPosition position;
  v1::Observation o;
  (*o.mutable_generic()->mutable_numeric())[std::string(1 << 20, 'n')] = 1;
  std::optional<session_internal::Refusal> r =
      session_internal::CheckObservation(o, false, position, options);
  ASSERT_TRUE(r.has_value());
  EXPECT_EQ(r->field, "observation.generic.numeric");
  EXPECT_LE(r->message.size(), kMaxMessageBytes);
  o.mutable_generic()->clear_numeric();
  (*o.mutable_generic()->mutable_categorical())["c"] =
      std::string(1 << 20, 'v');
  r = session_internal::CheckObservation(o, false, position, options);
  ASSERT_TRUE(r.has_value());
  EXPECT_EQ(r->field, "observation.generic.categorical");
  EXPECT_THAT(r->message, HasSubstr("value of 1048576 bytes"));
  EXPECT_LE(r->message.size(), kMaxMessageBytes);
  // A NaN under a long (allowed) name quotes the name, bounded.
  options.max_id_bytes = kMaxIdBytesLimit;
  o.mutable_generic()->clear_categorical();
  (*o.mutable_generic()
        ->mutable_numeric())[std::string(kMaxIdBytesLimit, 'n')] = std::nan("");
  r = session_internal::CheckObservation(o, false, position, options);
  ASSERT_TRUE(r.has_value());
  EXPECT_LE(r->message.size(), kMaxMessageBytes);
}

TEST(SessionLimitsTest, StartStringsAreLimitedBeforeAnyLookUp) {
  const SessionOptions options;
  const std::string huge(1 << 20, 'q');
  std::vector<std::pair<std::string, v1::Start>> cases;
  v1::Start s = StartFor(huge);
  cases.emplace_back("start.episode_id", s);
  s = StartFor("e");
  s.set_model_set(huge);
  cases.emplace_back("start.model_set", s);
  s = StartFor("e");
  s.add_engines(huge);
  cases.emplace_back("start.engines[0]", s);
  s = StartFor("e");
  s.mutable_options()->mutable_resume()->set_model_version(huge);
  cases.emplace_back("start.options.resume.model_version", s);
  s = StartFor("e");
  for (int i = 0; i <= kMaxStartEngines; ++i) s.add_engines("lstm");
  cases.emplace_back("start.engines", s);
  for (const auto& [field, start] : cases) {
    SCOPED_TRACE(field);
    const absl::Status status = CheckStartRequest(start, options);
    EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(status.message(), HasSubstr(field));
    EXPECT_LE(status.message().size(), kMaxMessageBytes);
    EXPECT_EQ(Session::Create(start, TestModels(), options).status().code(),
              absl::StatusCode::kInvalidArgument);
  }
  // An unknown engine's name is quoted, bounded.
  s = StartFor("e");
  s.add_engines(std::string(kMaxServedNameBytes, 'w'));
  const absl::Status unknown =
      Session::Create(s, TestModels(), options).status();
  EXPECT_EQ(unknown.code(), absl::StatusCode::kNotFound);
  EXPECT_LE(unknown.message().size(), kMaxMessageBytes);
}

TEST(SessionLimitsTest, DistinctActionsAreBoundedInBytes) {
  SessionOptions options;
  options.max_id_bytes = 1000;
  options.max_session_text_bytes = 10'000;
  std::unique_ptr<Session> session = NewSession(options);
  ASSERT_NE(session, nullptr);
  // Every observation names a new 1000-byte target: the tenth would pass
  // 10,000 bytes kept.
  int stepped = 0;
  v1::RequestError refused;
  for (int i = 0; i < 20; ++i) {
    v1::Observation o = BaseObservation(i * 0.1);
    v1::ActionState* a = o.mutable_manipulation()->mutable_action();
    a->set_type(v1::ACTION_TYPE_PICK_UP);
    a->set_phase(1);
    a->set_target(std::string(1000, static_cast<char>('a' + i)));
    std::vector<v1::EpisodeResponse> out;
    session->Handle(Obs(2 + i, o), &out);
    ASSERT_FALSE(out.empty());
    if (out[0].has_step()) {
      ++stepped;
    } else if (refused.code() == 0) {
      refused = out[0].error();
    }
  }
  EXPECT_EQ(stepped, 10);
  EXPECT_EQ(refused.code(),
            static_cast<int>(absl::StatusCode::kResourceExhausted));
  EXPECT_EQ(refused.field(), "observation.manipulation.action");
  EXPECT_THAT(refused.message(), HasSubstr("--max-session-text-bytes"));
  // The same action again keeps nothing more: taken.
  v1::Observation again = BaseObservation(5);
  v1::ActionState* a = again.mutable_manipulation()->mutable_action();
  a->set_type(v1::ACTION_TYPE_PICK_UP);
  a->set_phase(1);
  a->set_target(std::string(1000, 'a' + 9));
  std::vector<v1::EpisodeResponse> out;
  session->Handle(Obs(40, again), &out);
  ASSERT_FALSE(out.empty());
  EXPECT_TRUE(out[0].has_step());
}

TEST(SessionLimitsTest, PlanEventsWaitingForRawTicksAreBoundedInBytes) {
  SessionOptions options;
  options.max_note_bytes = 1000;
  options.max_session_text_bytes = 5'000;
  std::unique_ptr<Session> session = NewSession(options);
  ASSERT_NE(session, nullptr);
  // A raw sample opens a tick at 0; plan events after it wait.
  v1::EpisodeRequest raw;
  raw.set_seq(2);
  raw.mutable_raw()->set_t(0.0);
  raw.mutable_raw()->mutable_laser()->set_distance_m(0.5);
  std::vector<v1::EpisodeResponse> out;
  session->Handle(raw, &out);
  ASSERT_TRUE(out.empty()) << out[0].DebugString();
  int refused = 0;
  for (int i = 0; i < 10; ++i) {
    v1::PlanEvent e;
    e.set_kind(v1::PlanEvent::KIND_ACTION_PHASE);
    e.set_t(1.0 + i);
    e.set_note(std::string(1000, 'n'));
    out.clear();
    session->Handle(PlanRequest(3 + i, e), &out);
    if (!out.empty()) {
      ++refused;
      EXPECT_EQ(out[0].error().field(), "plan");
      EXPECT_EQ(out[0].error().code(),
                static_cast<int>(absl::StatusCode::kResourceExhausted));
    }
  }
  EXPECT_EQ(refused, 5);
}

TEST(SessionLimitsTest, DistinctObjectsPerEpisodeAreLimited) {
  SessionOptions options;
  options.max_episode_objects = 8;
  std::unique_ptr<Session> session = NewSession(options);
  ASSERT_NE(session, nullptr);
  v1::Observation o = BaseObservation(0);
  v1::ManipulationObservation* m = o.mutable_manipulation();
  const v1::ObjectBelief model = m->objects(0);
  int taken = 0;
  v1::RequestError refused;
  for (int i = 0; i < 6; ++i) {
    v1::Observation step = BaseObservation(0.1 * i);
    v1::ManipulationObservation* sm = step.mutable_manipulation();
    sm->clear_objects();
    // Two new objects a step: the fifth step would name the ninth.
    for (int k = 0; k < 2; ++k) {
      v1::ObjectBelief* b = sm->add_objects();
      *b = model;
      b->set_id("object_" + std::to_string(2 * i + k));
    }
    std::vector<v1::EpisodeResponse> out;
    session->Handle(Obs(2 + i, step), &out);
    ASSERT_FALSE(out.empty());
    if (out[0].has_step()) {
      ++taken;
    } else if (refused.code() == 0) {
      refused = out[0].error();
    }
  }
  EXPECT_EQ(taken, 4);
  EXPECT_EQ(refused.code(),
            static_cast<int>(absl::StatusCode::kResourceExhausted));
  EXPECT_EQ(refused.field(), "observation.manipulation.objects[0].id");
  EXPECT_THAT(refused.message(), HasSubstr("--max-episode-objects"));
}

// Every string at its limit: 16 KiB names everywhere, a 16 KiB robot note,
// objects that vanish and move, put-down-on placements, labels of every
// step. The Identification stays under the bound, and the bound under what
// a default client accepts.
TEST(SessionLimitsTest, TheLargestIdentificationFitsADefaultClient) {
  SessionOptions options;
  options.max_id_bytes = kMaxIdBytesLimit;
  options.max_note_bytes = kMaxNoteBytesLimit;
  options.max_steps = 400;
  options.max_session_text_bytes = 1 << 30;
  v1::Start start = StartFor(std::string(kMaxEpisodeIdBytes, 'e'));
  start.mutable_options()->set_include_labels(true);
  start.mutable_options()->set_identify_at_end_only(true);
  std::unique_ptr<Session> session = NewSession(options, start);
  ASSERT_NE(session, nullptr);
  const size_t bound = session_internal::IdentificationBound(
      *TestModels(), session->info().engines_size(), true, options);
  EXPECT_LE(bound, kMaxAnswerBytes);
  // The worst the flags allow at the default --max-steps.
  SessionOptions widest = options;
  widest.max_steps = SessionOptions().max_steps;
  EXPECT_LE(session_internal::IdentificationBound(
                *TestModels(), session->info().engines_size(), true, widest),
            kMaxAnswerBytes);

  const auto name = [](const std::string& what, int i) {
    std::string s = what + std::to_string(i) + "_";
    s.resize(kMaxIdBytesLimit, static_cast<char>('a' + i % 26));
    return s;
  };
  const v1::Observation base = BaseObservation(0);
  const v1::ObjectBelief model = base.manipulation().objects(0);
  uint64_t seq = 2;
  std::vector<v1::EpisodeResponse> out;
  // The robot's flag with a note at its limit.
  v1::PlanEvent flag;
  flag.set_kind(v1::PlanEvent::KIND_ANOMALY_DETECTED);
  flag.set_t(20.0);
  flag.set_note(std::string(kMaxNoteBytesLimit, '!'));
  bool flagged = false;
  for (uint32_t i = 0; i < options.max_steps; ++i) {
    const double t = 0.1 * i;
    if (!flagged && t >= 20.0) {
      session->Handle(PlanRequest(seq++, flag), &out);
      flagged = true;
    }
    v1::Observation o = base;
    o.set_t(t);
    v1::ManipulationObservation* m = o.mutable_manipulation();
    m->clear_objects();
    // Eight objects; each vanishes and comes back, and moves, in turn.
    for (int k = 0; k < 8; ++k) {
      v1::ObjectBelief* b = m->add_objects();
      *b = model;
      b->set_id(name("object", k));
      b->set_type(name("type", k));
      b->set_on(name("on", k));
      const int phase = static_cast<int>(i / 10 + k) % 4;
      b->set_existence(phase == 1 ? v1::EXISTENCE_NO : v1::EXISTENCE_YES);
      b->mutable_position()->set_x(phase == 3 ? 0.5 : 0.1 * k);
    }
    // Put-down-on actions between the objects, a new pair every 10 steps,
    // through their phases.
    v1::ActionState* a = m->mutable_action();
    a->set_type(v1::ACTION_TYPE_PUT_DOWN_ON);
    a->set_phase(1 + i % 6);
    a->set_target(name("object", static_cast<int>(i / 10) % 8));
    a->set_support(name("object", static_cast<int>(i / 10 + 1) % 8));
    m->set_sound(i % 7 == 0 ? v1::SOUND_CLASS_DROP : v1::SOUND_CLASS_NO_SOUND);
    m->set_gripper_force(i % 5 == 0 ? 0 : 50);
    m->set_gripper(v1::GRIPPER_STATE_CLOSED);
    out.clear();
    session->Handle(Obs(seq++, o), &out);
    ASSERT_FALSE(out.empty());
    ASSERT_TRUE(out[0].has_step()) << out[0].error().message();
  }
  v1::EpisodeRequest end;
  end.set_seq(seq);
  end.mutable_end();
  out.clear();
  session->Handle(end, &out);
  ASSERT_FALSE(out.empty());
  ASSERT_TRUE(out.back().has_identification());
  const v1::Identification& id = out.back().identification();
  EXPECT_GT(id.evidence_size(), 1);
  for (const v1::EngineVerdict& v : id.verdicts()) {
    EXPECT_EQ(v.labels_size(), static_cast<int>(options.max_steps));
  }
  const size_t bytes = out.back().ByteSizeLong();
  // Filled: the note and several 16 KiB names are in it.
  EXPECT_GT(bytes, 3 * static_cast<size_t>(kMaxIdBytesLimit));
  EXPECT_LE(bytes, bound);
  RecordProperty("identification_bytes", static_cast<int>(bytes));
  RecordProperty("bound_bytes", static_cast<int>(bound));
}

TEST(SessionLimitsTest, AStartWhoseIdentificationCouldNotFitIsRefused) {
  SessionOptions options;
  options.max_steps = 10'000'000;
  v1::Start start = StartFor("e");
  start.mutable_options()->set_include_labels(true);
  const absl::Status s = Session::Create(start, TestModels(), options).status();
  EXPECT_EQ(s.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(s.message(), HasSubstr("include_labels"));
  // Without labels it fits.
  start.mutable_options()->set_include_labels(false);
  EXPECT_TRUE(Session::Create(start, TestModels(), options).ok());
}

TEST(SessionLimitsTest, AnIdentifyAnswerPastWhatAClientAcceptsIsRefused) {
  // Refused requests are answered in the response: 60,000 of them are
  // more than 4 MiB of RequestErrors.
  v1::IdentifyRequest request;
  *request.mutable_start() = StartFor("e");
  for (int i = 0; i < 60'000; ++i) {
    request.add_observations()->set_t(std::numeric_limits<double>::quiet_NaN());
  }
  absl::StatusOr<v1::IdentifyResponse> r =
      RunIdentify(request, TestModels(), SessionOptions());
  EXPECT_EQ(r.status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_THAT(r.status().message(), HasSubstr("refused requests"));
  // A few are answered as usual.
  request.mutable_observations()->DeleteSubrange(10, 60'000 - 10);
  r = RunIdentify(request, TestModels(), SessionOptions());
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->errors_size(), 10);
}

}  // namespace
}  // namespace wentwrong::service
