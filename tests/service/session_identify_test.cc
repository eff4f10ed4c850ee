// The cause of an identification when nothing was detected: safe with a
// nominal detector and require_detection, the verdicts' consensus without.
#include "service/session_identify.h"

#include <gtest/gtest.h>

#include <vector>

#include "engine/features/encoder.h"
#include "tests/service/test_models.h"

namespace wentwrong::service::session_internal {
namespace {

const Episode& FindEpisode(const std::string& id) {
  for (const Episode& e : testing::SampleEpisodes().episodes) {
    if (e.info.id() == id) return e;
  }
  ADD_FAILURE() << "no sample episode " << id;
  return testing::SampleEpisodes().episodes.front();
}

// Identifies the whole of `episode` as a session on the test models would
// at End, with the detection given.
v1::Identification IdentifyEpisode(
    const Episode& episode, const SessionOptions& options,
    bool nominal_detector, const std::optional<v1::Detection>& detection) {
  auto models = testing::TestModels();
  absl::StatusOr<FeatureMatrix> x = EncodeEpisode(*models->encoder, episode);
  EXPECT_TRUE(x.ok()) << x.status();
  std::vector<double> times;
  for (const v1::EpisodeStep& s : episode.steps) {
    times.push_back(s.observation().t());
  }
  ActionHistory actions;
  evidence::EvidenceRecorder recorder(models->set.schema, models->set.classes);
  HistoryView view;
  view.x = x->data();
  view.steps = static_cast<uint32_t>(x->rows());
  view.width = static_cast<int>(x->cols());
  view.times = times.data();
  view.actions = &actions;
  IdentifyContext context;
  context.engines = &models->set.engines;
  context.classes = &models->set.classes;
  context.options = &options;
  context.detection = &detection;
  context.nominal_detector = nominal_detector;
  context.recorder = &recorder;
  std::vector<double> seconds;
  return Identify(v1::Identification::TRIGGER_END, view, context, &seconds);
}

TEST(SessionIdentifyTest, NothingDetectedUnderANominalDetectorIsSafe) {
  const Episode& episode = FindEpisode("ep007-dis-push");
  SessionOptions options;
  options.verdict.engines_detect = false;  // the paper's gate
  const v1::Identification id =
      IdentifyEpisode(episode, options, /*nominal_detector=*/true, {});
  // The engines still say what they voted ...
  int dis = 0;
  for (const v1::EngineVerdict& v : id.verdicts()) dis += v.cause() == "DIS";
  EXPECT_GE(dis, 3);
  // ... but with nothing detected the episode's cause is safe.
  EXPECT_EQ(id.cause(), testing::TestModels()->set.classes[kSafeClass]);
  EXPECT_FALSE(id.unknown());
}

TEST(SessionIdentifyTest, MostEnginesConfidentOfAnAnomalyDetectIt) {
  // The default gate: nothing detected, but most engines are confident of
  // DIS, so the episode is not answered safe.
  const Episode& episode = FindEpisode("ep007-dis-push");
  const v1::Identification id =
      IdentifyEpisode(episode, SessionOptions{}, /*nominal_detector=*/true, {});
  int confident = 0;
  for (const v1::EngineVerdict& v : id.verdicts()) {
    confident += v.cause() == "DIS" && v.confidence() >= 0.5;
  }
  ASSERT_GT(2 * confident, id.verdicts_size());
  EXPECT_EQ(id.cause(), "DIS");
  EXPECT_FALSE(id.unknown());
  EXPECT_FALSE(id.has_detection());
}

TEST(SessionIdentifyTest, WithoutRequireDetectionTheConsensusStands) {
  const Episode& episode = FindEpisode("ep007-dis-push");
  SessionOptions options;
  options.verdict.require_detection = false;
  EXPECT_EQ(IdentifyEpisode(episode, options, true, {}).cause(), "DIS");
  // Nor is detection required from a set without a nominal detector.
  EXPECT_EQ(IdentifyEpisode(episode, SessionOptions{}, false, {}).cause(),
            "DIS");
}

TEST(SessionIdentifyTest, ADetectionLetsTheConsensusName) {
  const Episode& episode = FindEpisode("ep007-dis-push");
  v1::Detection detection;
  detection.set_source(v1::Detection::SOURCE_NOMINAL_MODEL);
  detection.set_step(58);
  detection.set_t(5.8);
  const v1::Identification id =
      IdentifyEpisode(episode, SessionOptions{}, true, detection);
  EXPECT_EQ(id.cause(), "DIS");
  EXPECT_EQ(id.detection().step(), 58u);
}

}  // namespace
}  // namespace wentwrong::service::session_internal
