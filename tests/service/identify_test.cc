// Identification: what the session's verdicts are made of, and the
// whole-episode call.
#include <limits>
#include <map>
#include <numeric>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "engine/features/encoder.h"
#include "engine/identify/vote.h"
#include "engine/model/loader.h"
#include "engine/train/train.h"
#include "gmock/gmock.h"
#include "google/protobuf/util/message_differencer.h"
#include "gtest/gtest.h"
#include "service/session.h"
#include "tests/engine/train/toy_dataset.h"
#include "tests/service/test_models.h"

namespace wentwrong::service {
namespace {

using ::google::protobuf::util::MessageDifferencer;
using ::testing::ElementsAreArray;
using wentwrong::testing::IdentifyRequestFor;
using wentwrong::testing::SampleEpisodes;
using wentwrong::testing::TestModels;

const Episode& Sample(const std::string& id) {
  for (const Episode& e : SampleEpisodes().episodes) {
    if (e.info.id() == id) return e;
  }
  ADD_FAILURE() << "no sample episode " << id;
  return SampleEpisodes().episodes[0];
}

// The final identification of `request` run through a session.
v1::Identification Final(const v1::IdentifyRequest& request,
                         const SessionOptions& options = {}) {
  absl::StatusOr<v1::IdentifyResponse> r =
      RunIdentify(request, TestModels(), options);
  EXPECT_TRUE(r.ok()) << r.status();
  if (!r.ok() || r->identifications_size() == 0) return {};
  return r->identifications(r->identifications_size() - 1);
}

// End's verdicts equal the offline path: every engine's Label of the
// episode encoded with EncodeEpisode, then MajorityVote.
TEST(IdentifyTest, EndEqualsOfflineLabelAndVote) {
  const auto models = TestModels();
  for (const Episode& e : SampleEpisodes().episodes) {
    SCOPED_TRACE(e.info.id());
    v1::IdentifyRequest request = IdentifyRequestFor(e);
    request.mutable_start()->mutable_options()->set_include_labels(true);
    request.mutable_start()->mutable_options()->set_identify_at_end_only(true);
    const v1::Identification id = Final(request);
    EXPECT_EQ(id.trigger(), v1::Identification::TRIGGER_END);
    EXPECT_EQ(id.steps(), e.steps.size());
    absl::StatusOr<FeatureMatrix> x = EncodeEpisode(*models->encoder, e);
    ASSERT_TRUE(x.ok()) << x.status();
    ASSERT_EQ(id.verdicts_size(), static_cast<int>(models->set.engines.size()));
    for (size_t k = 0; k < models->set.engines.size(); ++k) {
      const Engine& engine = *models->set.engines[k];
      const v1::EngineVerdict& v = id.verdicts(static_cast<int>(k));
      EXPECT_EQ(v.engine(), engine.name());
      absl::StatusOr<Labelling> labelling = engine.Label(*x);
      ASSERT_TRUE(labelling.ok()) << labelling.status();
      const Vote vote = MajorityVote(labelling->labels, 4, VoteOptions());
      EXPECT_EQ(v.cause(), models->set.classes[vote.cause]) << engine.name();
      EXPECT_THAT(v.votes(), ElementsAreArray(vote.votes));
      EXPECT_THAT(v.labels(), ElementsAreArray(labelling->labels));
      if (vote.cause == kSafeClass) {
        EXPECT_FALSE(v.has_onset_step());
      } else {
        ASSERT_TRUE(v.has_onset_step());
        EXPECT_EQ(v.onset_step(), static_cast<uint32_t>(vote.onset_step));
        EXPECT_EQ(v.onset_t(), e.steps[vote.onset_step].observation().t());
        EXPECT_TRUE(MessageDifferencer::Equals(
            v.onset_action(),
            e.steps[vote.onset_step].observation().manipulation().action()));
        double sum = 0;
        for (int t = vote.onset_step; t < x->rows(); ++t) {
          sum += labelling->posteriors(t, vote.cause);
        }
        EXPECT_NEAR(v.confidence(), sum / (x->rows() - vote.onset_step), 1e-6);
      }
    }
  }
}

// The consensus is the cause most engines give; ties go to the earliest
// onset, then to the engine order.
TEST(IdentifyTest, ConsensusIsTheMostCommonVerdict) {
  for (const Episode& e : SampleEpisodes().episodes) {
    SCOPED_TRACE(e.info.id());
    const v1::Identification id = Final(IdentifyRequestFor(e));
    std::map<std::string, int> count;
    for (const auto& v : id.verdicts()) {
      ++count[v.cause()];
      EXPECT_EQ(v.labels_size(), 0);  // only with include_labels
    }
    int best = 0;
    for (const auto& [cause, n] : count) best = std::max(best, n);
    if (id.has_detection()) continue;  // UNKNOWN rules apply
    ASSERT_TRUE(count.count(id.cause())) << id.cause();
    EXPECT_EQ(count[id.cause()], best);
    EXPECT_FALSE(id.unknown());
  }
}

TEST(IdentifyTest, TheDetectionsIdentificationLabelsTheHistorySoFar) {
  const Episode& e = Sample("ep005-loc-push");
  v1::IdentifyRequest request = IdentifyRequestFor(e);
  v1::PlanEvent* flag = request.add_plan_events();
  flag->set_kind(v1::PlanEvent::KIND_ANOMALY_DETECTED);
  flag->set_t(e.steps[80].observation().t());
  request.mutable_start()->mutable_options()->set_include_labels(true);
  absl::StatusOr<v1::IdentifyResponse> r =
      RunIdentify(request, TestModels(), {});
  ASSERT_TRUE(r.ok()) << r.status();
  ASSERT_GE(r->identifications_size(), 2);
  const v1::Identification& at = r->identifications(0);
  EXPECT_EQ(at.trigger(), v1::Identification::TRIGGER_DETECTION);
  const uint32_t steps = at.detection().step() + 1;
  EXPECT_EQ(at.steps(), steps);
  EXPECT_LE(at.detection().step(), 80u);
  absl::StatusOr<FeatureMatrix> x = EncodeEpisode(*TestModels()->encoder, e);
  ASSERT_TRUE(x.ok());
  const FeatureMatrix prefix = x->topRows(steps);
  for (int k = 0; k < at.verdicts_size(); ++k) {
    absl::StatusOr<Labelling> l = TestModels()->set.engines[k]->Label(prefix);
    ASSERT_TRUE(l.ok());
    EXPECT_THAT(at.verdicts(k).labels(), ElementsAreArray(l->labels));
  }
}

// The robot flags a safe episode the engines call safe: something went
// wrong that no engine knows.
TEST(IdentifyTest, UnknownWhenDetectedButNoEngineIsConfident) {
  const Episode& e = Sample("ep003-safe-push");
  const v1::Identification plain = Final(IdentifyRequestFor(e));
  // The engines that call it safe (briefly trained engines may not all).
  v1::IdentifyRequest request = IdentifyRequestFor(e);
  for (const auto& v : plain.verdicts()) {
    if (v.cause() == "SAFE") request.mutable_start()->add_engines(v.engine());
  }
  ASSERT_GE(request.start().engines_size(), 2);
  const v1::Identification safe = Final(request);
  if (!safe.has_detection()) {
    EXPECT_EQ(safe.cause(), "SAFE");
    EXPECT_FALSE(safe.unknown());
  }
  v1::PlanEvent* flag = request.add_plan_events();
  flag->set_kind(v1::PlanEvent::KIND_ANOMALY_DETECTED);
  flag->set_t(e.steps[100].observation().t());
  const v1::Identification id = Final(request);
  EXPECT_EQ(id.cause(), kUnknownCause);
  EXPECT_TRUE(id.unknown());
  ASSERT_TRUE(id.has_detection());
  EXPECT_EQ(id.detection().source(), v1::Detection::SOURCE_ROBOT);
}

// With the threshold at 0, any engine's anomaly cause is confident enough;
// at 1 no brief-trained engine is.
TEST(IdentifyTest, UnknownThresholdDecides) {
  const Episode& e = Sample("ep004-dis-pick");
  v1::IdentifyRequest request = IdentifyRequestFor(e);
  v1::PlanEvent* flag = request.add_plan_events();
  flag->set_kind(v1::PlanEvent::KIND_ANOMALY_DETECTED);
  flag->set_t(e.steps[60].observation().t());
  SessionOptions lax;
  lax.verdict.unknown_confidence = 0;
  const v1::Identification id = Final(request, lax);
  bool any_anomaly = false;
  for (const auto& v : id.verdicts()) any_anomaly |= v.cause() != "SAFE";
  ASSERT_TRUE(any_anomaly) << "the test needs an engine to see the anomaly";
  EXPECT_FALSE(id.unknown());
  EXPECT_NE(id.cause(), "SAFE");
  EXPECT_NE(id.cause(), kUnknownCause);

  SessionOptions strict;
  strict.verdict.unknown_confidence = 1.0;
  const v1::Identification strict_id = Final(request, strict);
  bool all_below = true;
  for (const auto& v : strict_id.verdicts()) {
    all_below &= v.cause() == "SAFE" || v.confidence() < 1.0;
  }
  EXPECT_EQ(strict_id.unknown(), all_below);
}

TEST(ExpandIdentifyRequestTest, MergesByTimePlanEventsFirst) {
  v1::IdentifyRequest request;
  request.mutable_start()->set_episode_id("e");
  for (double t : {0.0, 0.1, 0.2}) request.add_observations()->set_t(t);
  for (double t : {0.1, 0.15, 0.3}) {
    v1::PlanEvent* p = request.add_plan_events();
    p->set_t(t);
    p->set_kind(v1::PlanEvent::KIND_ACTION_PHASE);
  }
  const std::vector<v1::EpisodeRequest> out = ExpandIdentifyRequest(request);
  std::vector<std::string> order;
  for (size_t i = 0; i < out.size(); ++i) {
    EXPECT_EQ(out[i].seq(), i + 1);
    switch (out[i].kind_case()) {
      case v1::EpisodeRequest::kStart:
        order.push_back("start");
        break;
      case v1::EpisodeRequest::kObservation:
        order.push_back(absl::StrCat("o", out[i].observation().t()));
        break;
      case v1::EpisodeRequest::kPlan:
        order.push_back(absl::StrCat("p", out[i].plan().t()));
        break;
      case v1::EpisodeRequest::kEnd:
        order.push_back("end");
        break;
      default:
        order.push_back("?");
    }
  }
  EXPECT_THAT(order, ::testing::ElementsAre("start", "o0", "p0.1", "o0.1",
                                            "p0.15", "o0.2", "p0.3", "end"));
  EXPECT_EQ(out[0].start().episode_id(), "e");
}

// RunIdentify answers exactly what a session driven with the expanded
// stream answers.
TEST(RunIdentifyTest, EqualsDrivingASession) {
  const Episode& e = Sample("ep009-loc-pick");
  v1::IdentifyRequest request = IdentifyRequestFor(e);
  request.set_include_steps(true);
  v1::PlanEvent* flag = request.add_plan_events();
  flag->set_kind(v1::PlanEvent::KIND_ANOMALY_DETECTED);
  flag->set_t(e.steps[70].observation().t());
  // A refused observation: its seq is the expanded stream's.
  request.mutable_observations(20)->set_t(
      std::numeric_limits<double>::quiet_NaN());
  absl::StatusOr<v1::IdentifyResponse> r =
      RunIdentify(request, TestModels(), {});
  ASSERT_TRUE(r.ok()) << r.status();

  const std::vector<v1::EpisodeRequest> stream = ExpandIdentifyRequest(request);
  absl::StatusOr<std::unique_ptr<Session>> s =
      Session::Create(stream[0].start(), TestModels(), {});
  ASSERT_TRUE(s.ok());
  EXPECT_TRUE(MessageDifferencer::Equals(r->session(), (*s)->info()));
  std::vector<v1::EpisodeResponse> answers;
  for (size_t i = 1; i < stream.size(); ++i) (*s)->Handle(stream[i], &answers);
  int steps = 0, ids = 0, errors = 0;
  for (const v1::EpisodeResponse& a : answers) {
    if (a.has_step()) {
      ASSERT_LT(steps, r->steps_size());
      EXPECT_TRUE(MessageDifferencer::Equals(a.step(), r->steps(steps++)));
    } else if (a.has_identification()) {
      ASSERT_LT(ids, r->identifications_size());
      EXPECT_TRUE(MessageDifferencer::Equals(a.identification(),
                                             r->identifications(ids++)));
    } else if (a.has_error()) {
      ASSERT_LT(errors, r->errors_size());
      EXPECT_TRUE(MessageDifferencer::Equals(a, r->errors(errors++)));
    }
  }
  EXPECT_EQ(steps, r->steps_size());
  EXPECT_EQ(steps, static_cast<int>(e.steps.size()) - 1);
  EXPECT_EQ(ids, r->identifications_size());
  ASSERT_EQ(r->errors_size(), 1);
  EXPECT_EQ(r->errors(0).error().field(), "observation.t");
  // Start is seq 1 and observation 20 comes 21st (no plan event before it).
  EXPECT_EQ(r->errors(0).seq(), 22u);
}

TEST(RunIdentifyTest, RefusesABadStartAndLeavesStepsOut) {
  v1::IdentifyRequest request = IdentifyRequestFor(Sample("ep001-safe-pick"));
  request.mutable_start()->clear_episode_id();
  EXPECT_EQ(RunIdentify(request, TestModels(), {}).status().code(),
            absl::StatusCode::kInvalidArgument);
  request.mutable_start()->set_episode_id("x");
  absl::StatusOr<v1::IdentifyResponse> r =
      RunIdentify(request, TestModels(), {});
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->steps_size(), 0);
  EXPECT_GE(r->identifications_size(), 1);
}

}  // namespace
}  // namespace wentwrong::service

namespace wentwrong::service {
namespace {

// Whatever fires first (the detector, a rule), its Identification follows
// the first StepResult that says detected, once.
TEST(IdentifyTest, DetectionIdentificationFollowsTheFirstDetectedStepOnce) {
  int detected_episodes = 0;
  for (const Episode& e : SampleEpisodes().episodes) {
    SCOPED_TRACE(e.info.id());
    const std::vector<v1::EpisodeRequest> stream =
        ExpandIdentifyRequest(IdentifyRequestFor(e));
    absl::StatusOr<std::unique_ptr<Session>> s =
        Session::Create(stream[0].start(), TestModels(), {});
    ASSERT_TRUE(s.ok());
    std::vector<v1::EpisodeResponse> out;
    for (size_t i = 1; i < stream.size(); ++i) (*s)->Handle(stream[i], &out);
    int detections = 0;
    bool seen_detected = false;
    for (size_t k = 0; k < out.size(); ++k) {
      if (out[k].has_step() && out[k].step().detected() && !seen_detected) {
        seen_detected = true;
        ASSERT_LT(k + 1, out.size());
        ASSERT_TRUE(out[k + 1].has_identification());
        const v1::Identification& id = out[k + 1].identification();
        EXPECT_EQ(id.trigger(), v1::Identification::TRIGGER_DETECTION);
        EXPECT_EQ(id.detection().step(), out[k].step().step());
        EXPECT_EQ(id.steps(), out[k].step().step() + 1);
        EXPECT_EQ(out[k + 1].seq(), out[k].seq());
      }
      if (out[k].has_identification() &&
          out[k].identification().trigger() ==
              v1::Identification::TRIGGER_DETECTION) {
        ++detections;
      }
    }
    EXPECT_EQ(detections, seen_detected ? 1 : 0);
    detected_episodes += seen_detected;
    if (seen_detected) {
      // The detector's score is what fired, or a rule or nothing else.
      EXPECT_TRUE(out.back().identification().has_detection());
    }
  }
  // The anomalous samples are detected (by the detector or a rule).
  EXPECT_GE(detected_episodes, 4);
}

// A generic (CSV-like) model set: the toy data set's classes SAFE, UP, DOWN
// and numeric columns "a" and "b".
std::shared_ptr<const ServingModelSet> GenericModels() {
  static const std::shared_ptr<const ServingModelSet> models = [] {
    const Dataset d = wentwrong::testing::ToyDataset();
    std::vector<int> all(d.episodes.size());
    std::iota(all.begin(), all.end(), 0);
    model::ModelSetVersion version;
    version.name = "toy";
    version.version = "1";
    for (const char* engine : {"hmm", "crf-lbfgs"}) {
      TrainOptions o;
      if (std::string(engine) == "crf-lbfgs") {
        o.params = {{"max_iterations", "30"}};
      }
      absl::StatusOr<TrainResult> r = train::TrainEngine(d, all, engine, o);
      EXPECT_TRUE(r.ok()) << r.status();
      version.bundles.push_back(r->bundle);
    }
    absl::StatusOr<model::LoadedModelSet> loaded = model::LoadEngines(version);
    EXPECT_TRUE(loaded.ok()) << loaded.status();
    absl::StatusOr<std::shared_ptr<const ServingModelSet>> s =
        ServingModelSet::Create(*std::move(loaded));
    EXPECT_TRUE(s.ok()) << s.status();
    return *s;
  }();
  return models;
}

TEST(GenericSessionTest, RefusesWhatTheGenericEncoderCannotRead) {
  absl::StatusOr<std::unique_ptr<Session>> s =
      Session::Create(IdentifyRequestFor(Sample("ep001-safe-pick")).start(),
                      GenericModels(), {});
  ASSERT_TRUE(s.ok()) << s.status();
  std::vector<v1::EpisodeResponse> out;
  v1::EpisodeRequest r;
  r.set_seq(2);
  *r.mutable_observation() = Sample("ep001-safe-pick").steps[0].observation();
  (*s)->Handle(r, &out);
  ASSERT_EQ(out.size(), 1u);
  EXPECT_EQ(out[0].error().field(), "observation.generic");
  r.set_seq(3);
  r.mutable_observation()->Clear();
  (*r.mutable_observation()->mutable_generic()->mutable_numeric())["a"] =
      std::numeric_limits<double>::quiet_NaN();
  (*r.mutable_observation()->mutable_generic()->mutable_numeric())["b"] = 0;
  (*s)->Handle(r, &out);
  ASSERT_EQ(out.size(), 2u);
  EXPECT_EQ(out[1].error().field(), "observation.generic.numeric[\"a\"]");
  r.set_seq(4);
  r.mutable_observation()->mutable_generic()->mutable_numeric()->erase("a");
  (*s)->Handle(r, &out);
  ASSERT_EQ(out.size(), 3u);
  EXPECT_EQ(out[2].error().field(), "observation.generic.numeric");
  EXPECT_THAT(out[2].error().message(), ::testing::HasSubstr("\"a\""));
  EXPECT_EQ((*s)->steps(), 0u);
}

TEST(GenericSessionTest, IdentifiesWithFeatureEvidence) {
  const Dataset d = wentwrong::testing::ToyDataset();
  const Episode& up = d.episodes[7];  // an UP episode
  ASSERT_EQ(up.info.cause(), "UP");
  v1::IdentifyRequest request = IdentifyRequestFor(up);
  SessionOptions options;
  options.evidence.feature_departure = 1.5;
  absl::StatusOr<v1::IdentifyResponse> r =
      RunIdentify(request, GenericModels(), options);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->session().model_set(), "toy");
  EXPECT_EQ(r->errors_size(), 0);
  const v1::Identification& id =
      r->identifications(r->identifications_size() - 1);
  EXPECT_EQ(id.cause(), "UP");
  bool names_a = false;
  for (const v1::Evidence& e : id.evidence()) {
    names_a |= e.kind() == v1::Evidence::KIND_FEATURE && e.object() == "a";
  }
  EXPECT_TRUE(names_a) << id.DebugString();
}

}  // namespace
}  // namespace wentwrong::service
