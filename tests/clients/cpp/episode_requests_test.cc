// The request stream EpisodeRequests makes of a recorded episode.
#include "clients/cpp/episode_requests.h"

#include <cstdlib>
#include <filesystem>

#include "gtest/gtest.h"

namespace wentwrong::client {
namespace {

const Dataset& Sample() {
  static const Dataset* dataset = [] {
    const char* root = std::getenv("WENTWRONG_SOURCE_DIR");
    const std::filesystem::path dir =
        std::filesystem::path(root != nullptr ? root : "../../..") / "data" /
        "sample";
    absl::StatusOr<Dataset> read = ReadDataset(dir);
    EXPECT_TRUE(read.ok()) << read.status();
    return new Dataset(read.ok() ? *std::move(read) : Dataset{});
  }();
  return *dataset;
}

TEST(EpisodeRequestsTest, StartThenEveryStepThenEnd) {
  ASSERT_FALSE(Sample().episodes.empty());
  const Episode& episode = Sample().episodes[0];
  EpisodeRequestOptions options;
  options.model_set = "default";
  options.engines = {"lstm", "hmm"};
  options.start_options.set_include_labels(true);
  const std::vector<v1::EpisodeRequest> requests =
      EpisodeRequests(episode, options);

  ASSERT_EQ(requests.size(), episode.steps.size() + 2);
  ASSERT_TRUE(requests.front().has_start());
  EXPECT_EQ(requests.front().seq(), 1u);
  const v1::Start& start = requests.front().start();
  EXPECT_EQ(start.episode_id(), episode.info.id());
  EXPECT_EQ(start.model_set(), "default");
  ASSERT_EQ(start.engines_size(), 2);
  EXPECT_EQ(start.engines(1), "hmm");
  EXPECT_TRUE(start.options().include_labels());
  for (size_t i = 0; i < episode.steps.size(); ++i) {
    const v1::EpisodeRequest& r = requests[i + 1];
    EXPECT_EQ(r.seq(), i + 2);
    ASSERT_TRUE(r.has_observation()) << "seq " << r.seq();
    EXPECT_EQ(r.observation().SerializeAsString(),
              episode.steps[i].observation().SerializeAsString());
  }
  EXPECT_TRUE(requests.back().has_end());
  EXPECT_EQ(requests.back().seq(), episode.steps.size() + 2);
}

TEST(EpisodeRequestsTest, EpisodeIdOverride) {
  EpisodeRequestOptions options;
  options.episode_id = "robot-7";
  const auto requests = EpisodeRequests(Sample().episodes.at(1), options);
  EXPECT_EQ(requests.front().start().episode_id(), "robot-7");
  EXPECT_TRUE(requests.front().start().engines().empty());
}

TEST(EpisodeRequestsTest, EmptyEpisodeIsStartAndEnd) {
  Episode empty;
  empty.info.set_id("nothing");
  const auto requests = EpisodeRequests(empty);
  ASSERT_EQ(requests.size(), 2u);
  EXPECT_TRUE(requests[0].has_start());
  EXPECT_TRUE(requests[1].has_end());
  EXPECT_EQ(requests[1].seq(), 2u);
}

TEST(EpisodeRequestsTest, PlanEventsFollowTheRecordedActions) {
  const Episode& episode = Sample().episodes.at(0);
  EpisodeRequestOptions options;
  options.plan_events = true;
  const auto requests = EpisodeRequests(episode, options);
  ASSERT_GT(requests.size(), episode.steps.size() + 2);

  uint64_t seq = 0;
  size_t observations = 0, starts = 0;
  v1::ActionState running;  // what the plan events say runs
  for (const v1::EpisodeRequest& r : requests) {
    EXPECT_EQ(r.seq(), ++seq);
    if (r.has_plan()) {
      const v1::PlanEvent& p = r.plan();
      // Every plan event carries the time of the observation after it.
      const v1::EpisodeRequest& next = requests[seq];
      ASSERT_TRUE(next.has_observation() || next.has_plan());
      if (p.kind() == v1::PlanEvent::KIND_ACTION_END) running.Clear();
      if (p.kind() == v1::PlanEvent::KIND_ACTION_START) {
        running = p.action();
        ++starts;
      }
      if (p.kind() == v1::PlanEvent::KIND_ACTION_PHASE) {
        running.set_phase(p.action().phase());
      }
    }
    if (r.has_observation()) {
      ++observations;
      const v1::ActionState& action = r.observation().manipulation().action();
      EXPECT_EQ(running.SerializeAsString(), action.SerializeAsString())
          << "seq " << r.seq();
    }
  }
  EXPECT_EQ(observations, episode.steps.size());
  EXPECT_GE(starts, 2u);  // a pick episode has several actions
}

TEST(PlanEventsBetweenTest, KindsOfChange) {
  v1::ActionState none, push, push2, pick;
  push.set_type(v1::ACTION_TYPE_PUSH);
  push.set_phase(1);
  push.set_target("block_a");
  push2 = push;
  push2.set_phase(2);
  pick.set_type(v1::ACTION_TYPE_PICK_UP);
  pick.set_phase(1);
  pick.set_target("block_a");

  EXPECT_TRUE(PlanEventsBetween(push, push, 1).empty());
  EXPECT_TRUE(PlanEventsBetween(none, none, 1).empty());
  auto start = PlanEventsBetween(none, push, 1.5);
  ASSERT_EQ(start.size(), 1u);
  EXPECT_EQ(start[0].kind(), v1::PlanEvent::KIND_ACTION_START);
  EXPECT_EQ(start[0].t(), 1.5);
  EXPECT_EQ(start[0].action().target(), "block_a");
  auto phase = PlanEventsBetween(push, push2, 2);
  ASSERT_EQ(phase.size(), 1u);
  EXPECT_EQ(phase[0].kind(), v1::PlanEvent::KIND_ACTION_PHASE);
  EXPECT_EQ(phase[0].action().phase(), 2u);
  auto change = PlanEventsBetween(push2, pick, 3);
  ASSERT_EQ(change.size(), 2u);
  EXPECT_EQ(change[0].kind(), v1::PlanEvent::KIND_ACTION_END);
  EXPECT_EQ(change[1].kind(), v1::PlanEvent::KIND_ACTION_START);
  auto end = PlanEventsBetween(pick, none, 4);
  ASSERT_EQ(end.size(), 1u);
  EXPECT_EQ(end[0].kind(), v1::PlanEvent::KIND_ACTION_END);
}

TEST(RawEpisodeRequestsTest, RawSamplesAndDerivedPlanEventsMergedByTime) {
  ASSERT_FALSE(Sample().episodes.empty());
  const Episode& episode = Sample().episodes[0];
  std::vector<v1::RawSample> raw;
  for (const v1::EpisodeStep& step : episode.steps) {
    v1::RawSample& at = raw.emplace_back();
    at.set_t(step.observation().t());
    at.mutable_laser()->set_distance_m(0.5);
    v1::RawSample& after = raw.emplace_back();
    after.set_t(step.observation().t() + 0.05);
    after.mutable_gripper()->set_finger_position(100);
  }
  EpisodeRequestOptions options;
  options.model_set = "default";
  const std::vector<v1::EpisodeRequest> requests =
      RawEpisodeRequests(episode, raw, options);
  ASSERT_GE(requests.size(), raw.size() + 2);
  EXPECT_EQ(requests.front().start().episode_id(), episode.info.id());
  EXPECT_EQ(requests.front().start().model_set(), "default");
  EXPECT_TRUE(requests.back().has_end());
  size_t raws = 0, plans = 0;
  double last_t = -1;
  v1::ActionState running;
  for (size_t i = 0; i < requests.size(); ++i) {
    const v1::EpisodeRequest& r = requests[i];
    EXPECT_EQ(r.seq(), i + 1);
    EXPECT_FALSE(r.has_observation());
    if (!r.has_raw() && !r.has_plan()) continue;
    const double t = r.has_raw() ? r.raw().t() : r.plan().t();
    EXPECT_GE(t, last_t);
    last_t = t;
    if (r.has_raw()) {
      // Each sample at a step's time sees the plan as of that step.
      if (r.raw().has_laser()) {
        const v1::ActionState& recorded =
            episode.steps[raws / 2].observation().manipulation().action();
        EXPECT_EQ(running.type(), recorded.type()) << "t " << t;
        EXPECT_EQ(running.phase(), recorded.phase()) << "t " << t;
      }
      ++raws;
    } else {
      ++plans;
      switch (r.plan().kind()) {
        case v1::PlanEvent::KIND_ACTION_START:
          running = r.plan().action();
          break;
        case v1::PlanEvent::KIND_ACTION_PHASE:
          running.set_phase(r.plan().action().phase());
          break;
        case v1::PlanEvent::KIND_ACTION_END:
          running.Clear();
          break;
        default:
          break;
      }
    }
  }
  EXPECT_EQ(raws, raw.size());
  EXPECT_GT(plans, 0u);
  EXPECT_EQ(requests.size(), raws + plans + 2);
}

}  // namespace
}  // namespace wentwrong::client
