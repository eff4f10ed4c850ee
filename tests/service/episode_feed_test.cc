// EpisodeFeed: real sessions on the test models report to it; watchers read
// their events while the sessions run (on other threads too).
#include "service/episode_feed.h"

#include <atomic>
#include <chrono>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "nlohmann/json.hpp"
#include "service/metrics.h"
#include "service/session.h"
#include "tests/service/test_models.h"

namespace wentwrong::service {
namespace {

using Json = nlohmann::json;
using ::testing::HasSubstr;
using wentwrong::testing::SampleEpisodes;
using wentwrong::testing::TestModels;

constexpr auto kWait = std::chrono::milliseconds(2000);

// The feed's observer, counting the watched steps the session reports.
class CountingObserver final : public SessionObserver {
 public:
  explicit CountingObserver(std::unique_ptr<SessionObserver> inner)
      : inner_(std::move(inner)) {}
  void OnStep(const std::vector<std::string>& e,
              const std::vector<double>& s) override {
    inner_->OnStep(e, s);
  }
  void OnRefused(int code) override { inner_->OnRefused(code); }
  void OnDetection(const v1::Detection& d) override { inner_->OnDetection(d); }
  void OnIdentification(const v1::Identification& id,
                        const std::vector<double>& s) override {
    inner_->OnIdentification(id, s);
  }
  const std::atomic<bool>* WatchFlag(const v1::SessionInfo& info) override {
    return inner_->WatchFlag(info);
  }
  void OnWatchedStep(const v1::SessionInfo& info, const v1::Observation& o,
                     const v1::StepResult& step) override {
    ++watched_steps;
    inner_->OnWatchedStep(info, o, step);
  }
  void OnSessionIdentification(const v1::SessionInfo& info,
                               const v1::Identification& id) override {
    inner_->OnSessionIdentification(info, id);
  }
  void OnSessionClosed(const v1::SessionInfo& info) override {
    inner_->OnSessionClosed(info);
  }
  std::atomic<int> watched_steps{0};

 private:
  std::unique_ptr<SessionObserver> inner_;
};

// One episode driven through a real Session reporting to the feed.
class EpisodeRun {
 public:
  EpisodeRun(EpisodeFeed& feed, const Episode& episode,
             const std::string& id = "")
      : episode_(episode),
        observer_(feed.NewObserver(metrics_.NewSessionObserver())) {
    v1::Start start;
    start.set_episode_id(id.empty() ? episode.info.id() : id);
    absl::StatusOr<std::unique_ptr<Session>> session =
        Session::Create(start, TestModels(), SessionOptions{}, &observer_);
    EXPECT_TRUE(session.ok()) << session.status();
    if (session.ok()) session_ = *std::move(session);
  }
  size_t size() const { return episode_.steps.size(); }
  // Steps [from, to) of the episode.
  void Step(size_t from, size_t to) {
    if (session_ == nullptr) return;  // Create failed (reported)
    for (size_t i = from; i < to && i < size(); ++i) {
      v1::EpisodeRequest request;
      request.set_seq(i + 2);
      *request.mutable_observation() = episode_.steps[i].observation();
      std::vector<v1::EpisodeResponse> out;
      session_->Handle(request, &out);
    }
  }
  void End() {
    if (session_ == nullptr) return;
    v1::EpisodeRequest request;
    request.set_seq(size() + 2);
    request.mutable_end();
    std::vector<v1::EpisodeResponse> out;
    session_->Handle(request, &out);
  }
  void Close() { session_.reset(); }
  int watched_steps() const { return observer_.watched_steps.load(); }

 private:
  const Episode& episode_;
  Metrics metrics_;
  CountingObserver observer_;
  std::unique_ptr<Session> session_;
};

// Everything a watcher gets until its end event (or a wait times out).
std::vector<FeedEvent> ReadAll(FeedWatcher& watcher) {
  std::vector<FeedEvent> events;
  while (watcher.Next(kWait, &events)) {
    if (!events.empty() && events.back().type == "end") break;
  }
  return events;
}

std::vector<std::string> Types(const std::vector<FeedEvent>& events) {
  std::vector<std::string> types;
  for (const FeedEvent& e : events) types.push_back(e.type);
  return types;
}

const Episode& AnEpisode() { return SampleEpisodes().episodes.at(2); }

TEST(EpisodeFeedTest, AWatcherGetsTheSnapshotEveryStepInOrderTheVerdictAndEnd) {
  EpisodeFeed feed;
  EpisodeRun run(feed, AnEpisode());
  absl::StatusOr<std::unique_ptr<FeedWatcher>> watcher =
      feed.Watch(AnEpisode().info.id());
  ASSERT_TRUE(watcher.ok()) << watcher.status();
  run.Step(0, run.size());
  run.End();
  run.Close();
  const std::vector<FeedEvent> events = ReadAll(**watcher);
  ASSERT_GE(events.size(), run.size() + 3);
  EXPECT_EQ(events.front().type, "snapshot");
  const Json snapshot = Json::parse(*events.front().data);
  EXPECT_EQ(snapshot["episodeId"], AnEpisode().info.id());
  EXPECT_EQ(snapshot["steps"], 0);
  const size_t classes = snapshot["classes"].size();
  const size_t engines = snapshot["engines"].size();
  ASSERT_GT(classes, 1u);
  ASSERT_GT(engines, 0u);

  uint32_t next_step = 0;
  int identifications = 0;
  for (size_t i = 1; i + 1 < events.size(); ++i) {
    const Json data = Json::parse(*events[i].data);
    if (events[i].type == "step") {
      EXPECT_EQ(identifications, 0) << "a step after the final verdict";
      EXPECT_EQ(data["step"], next_step++);
      const auto& m = AnEpisode().steps[data["step"]].observation();
      EXPECT_DOUBLE_EQ(data["force"], m.manipulation().gripper_force());
      EXPECT_DOUBLE_EQ(data["finger"], m.manipulation().finger_position());
      EXPECT_EQ(data["objects"].size(), m.manipulation().objects_size());
      ASSERT_EQ(data["engines"].size(), engines);
      EXPECT_EQ(data["engines"][0]["p"].size(), classes);
    } else {
      ASSERT_EQ(events[i].type, "identification");
      EXPECT_FALSE(data["cause"].get<std::string>().empty());
      EXPECT_EQ(data["verdicts"].size(), engines);
      if (data["trigger"] == "TRIGGER_END") ++identifications;
    }
  }
  EXPECT_EQ(next_step, run.size());
  EXPECT_EQ(identifications, 1);
  EXPECT_EQ(events.back().type, "end");
  EXPECT_EQ(Json::parse(*events.back().data)["steps"], run.size());
  // Done: nothing more, at once.
  std::vector<FeedEvent> more;
  EXPECT_FALSE((*watcher)->Next(kWait, &more));
  EXPECT_TRUE(more.empty());
}

TEST(EpisodeFeedTest, UnwatchedStepsAreNotReportedNorQueued) {
  EpisodeFeed feed;
  EpisodeRun run(feed, AnEpisode());
  const size_t half = run.size() / 2;
  run.Step(0, half);
  EXPECT_EQ(run.watched_steps(), 0);
  ASSERT_EQ(feed.Active().size(), 1u);
  EXPECT_EQ(feed.Active()[0].steps, half);
  EXPECT_EQ(feed.Active()[0].watchers, 0u);
  {
    absl::StatusOr<std::unique_ptr<FeedWatcher>> watcher =
        feed.Watch(AnEpisode().info.id());
    ASSERT_TRUE(watcher.ok()) << watcher.status();
    EXPECT_EQ(feed.Active()[0].watchers, 1u);
    run.Step(half, half + 3);
    EXPECT_EQ(run.watched_steps(), 3);
    std::vector<FeedEvent> events;
    ASSERT_TRUE((*watcher)->Next(kWait, &events));
    ASSERT_EQ(Types(events),
              (std::vector<std::string>{"snapshot", "step", "step", "step"}));
    EXPECT_EQ(Json::parse(*events[0].data)["steps"], half);
    EXPECT_EQ(Json::parse(*events[1].data)["step"], half);
  }
  EXPECT_EQ(feed.watchers(), 0u);
  EXPECT_EQ(feed.Active()[0].watchers, 0u);
  run.Step(half + 3, run.size());
  EXPECT_EQ(run.watched_steps(), 3);
  EXPECT_EQ(feed.Active()[0].steps, run.size());
}

TEST(EpisodeFeedTest, AFullQueueReportsHowManyStepsWereMissed) {
  EpisodeFeedOptions options;
  options.queue_length = 5;
  EpisodeFeed feed(options);
  EpisodeRun run(feed, AnEpisode());
  absl::StatusOr<std::unique_ptr<FeedWatcher>> watcher =
      feed.Watch(AnEpisode().info.id());
  ASSERT_TRUE(watcher.ok()) << watcher.status();
  run.Step(0, 20);
  std::vector<FeedEvent> events;
  ASSERT_TRUE((*watcher)->Next(kWait, &events));
  ASSERT_EQ(Types(events),
            (std::vector<std::string>{"snapshot", "step", "step", "step",
                                      "step", "step", "missed"}));
  EXPECT_EQ(Json::parse(*events.back().data)["missed"], 15);
  // After the read the queue takes steps again; the verdict and the end
  // are queued even when it is full.
  run.Step(20, run.size());
  run.End();
  run.Close();
  events.clear();
  ASSERT_TRUE((*watcher)->Next(kWait, &events));
  const std::vector<std::string> types = Types(events);
  ASSERT_GE(types.size(), 8u);
  EXPECT_EQ(Json::parse(*events[0].data)["step"], 20);
  EXPECT_EQ(types[5], "missed");
  EXPECT_EQ(Json::parse(*events[5].data)["missed"],
            static_cast<int>(run.size()) - 25);
  EXPECT_EQ(types.back(), "end");
  EXPECT_EQ(types[types.size() - 2], "identification");
}

TEST(EpisodeFeedTest, ManyWatchersOnThreadsEachSeeEveryStep) {
  constexpr int kWatchers = 6;
  EpisodeFeed feed;
  EpisodeRun run(feed, AnEpisode());
  std::vector<std::unique_ptr<FeedWatcher>> watchers;
  for (int i = 0; i < kWatchers; ++i) {
    absl::StatusOr<std::unique_ptr<FeedWatcher>> w =
        feed.Watch(AnEpisode().info.id());
    ASSERT_TRUE(w.ok()) << w.status();
    watchers.push_back(*std::move(w));
  }
  std::vector<std::vector<FeedEvent>> seen(kWatchers);
  std::vector<std::thread> readers;
  for (int i = 0; i < kWatchers; ++i) {
    readers.emplace_back([&, i] { seen[i] = ReadAll(*watchers[i]); });
  }
  std::thread session([&] {
    run.Step(0, run.size());
    run.End();
    run.Close();
  });
  session.join();
  for (std::thread& t : readers) t.join();
  for (const std::vector<FeedEvent>& events : seen) {
    uint32_t next = 0;
    for (const FeedEvent& e : events) {
      if (e.type == "step") {
        EXPECT_EQ(Json::parse(*e.data)["step"], next++);
      }
      EXPECT_NE(e.type, "missed");
    }
    EXPECT_EQ(next, run.size());
    ASSERT_FALSE(events.empty());
    EXPECT_EQ(events.back().type, "end");
  }
}

TEST(EpisodeFeedTest, WatchersAreLimitedAndReleasedWhenTheyGo) {
  EpisodeFeedOptions options;
  options.max_watchers = 2;
  EpisodeFeed feed(options);
  EpisodeRun run(feed, AnEpisode());
  const std::string id = AnEpisode().info.id();
  auto first = feed.Watch(id);
  auto second = feed.Watch(id);
  ASSERT_TRUE(first.ok() && second.ok());
  absl::StatusOr<std::unique_ptr<FeedWatcher>> third = feed.Watch(id);
  ASSERT_FALSE(third.ok());
  EXPECT_EQ(third.status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_THAT(third.status().message(), HasSubstr("--dashboard-max-watchers"));
  first->reset();
  EXPECT_TRUE(feed.Watch(id).ok());
}

TEST(EpisodeFeedTest, AWatcherLeavingMidEpisodeLeavesTheSessionRunning) {
  EpisodeFeed feed;
  EpisodeRun run(feed, AnEpisode());
  auto watcher = feed.Watch(AnEpisode().info.id());
  ASSERT_TRUE(watcher.ok());
  std::thread session([&] {
    run.Step(0, run.size());
    run.End();
  });
  std::vector<FeedEvent> events;
  ASSERT_TRUE((*watcher)->Next(kWait, &events));
  watcher->reset();  // the dashboard closed its tab
  session.join();
  EXPECT_EQ(feed.watchers(), 0u);
  ASSERT_EQ(feed.Active().size(), 1u);
  EXPECT_EQ(feed.Active()[0].steps, run.size());
  EXPECT_FALSE(feed.Active()[0].cause.empty());
}

TEST(EpisodeFeedTest, ListsRunningSessionsAndKeepsRecentIdentifications) {
  EpisodeFeedOptions options;
  options.recent_identifications = 2;
  EpisodeFeed feed(options);
  EXPECT_EQ(feed.ActiveJson(), R"({"episodes":[]})");
  EXPECT_EQ(feed.Watch("absent").status().code(), absl::StatusCode::kNotFound);
  const auto& episodes = SampleEpisodes().episodes;
  for (int i = 0; i < 3; ++i) {
    EpisodeRun run(feed, episodes.at(i));
    run.Step(0, 2);
    const Json active = Json::parse(feed.ActiveJson());
    ASSERT_EQ(active["episodes"].size(), 1u);
    EXPECT_EQ(active["episodes"][0]["episodeId"], episodes.at(i).info.id());
    EXPECT_EQ(active["episodes"][0]["steps"], 2);
    run.Step(2, run.size());
    run.End();
  }
  EXPECT_EQ(feed.ActiveJson(), R"({"episodes":[]})");
  EXPECT_EQ(feed.Watch(episodes.at(0).info.id()).status().code(),
            absl::StatusCode::kNotFound);
  const Json recent = Json::parse(feed.RecentJson());
  ASSERT_GE(recent["identifications"].size(), 1u);
  ASSERT_LE(recent["identifications"].size(), 2u);
  const Json& newest = recent["identifications"][0];
  EXPECT_EQ(newest["episodeId"], episodes.at(2).info.id());
  EXPECT_EQ(newest["trigger"], "END");
  EXPECT_FALSE(newest["cause"].get<std::string>().empty());
}

TEST(EpisodeFeedTest, TheNewestSessionOfAnEpisodeIsWatched) {
  EpisodeFeed feed;
  EpisodeRun older(feed, AnEpisode());
  EpisodeRun newer(feed, AnEpisode());
  older.Step(0, 3);
  auto watcher = feed.Watch(AnEpisode().info.id());
  ASSERT_TRUE(watcher.ok());
  std::vector<FeedEvent> events;
  ASSERT_TRUE((*watcher)->Next(kWait, &events));
  EXPECT_EQ(Json::parse(*events[0].data)["steps"], 0);
  EXPECT_EQ((*watcher)->session(), feed.Active().back().session);
}

TEST(EpisodeFeedTest, ShutdownEndsWatchersAndRefusesNewOnes) {
  EpisodeFeed feed;
  EpisodeRun run(feed, AnEpisode());
  auto watcher = feed.Watch(AnEpisode().info.id());
  ASSERT_TRUE(watcher.ok());
  std::thread reader([&] {
    const std::vector<FeedEvent> events = ReadAll(**watcher);
    ASSERT_FALSE(events.empty());
    EXPECT_EQ(events.back().type, "end");
    EXPECT_THAT(*events.back().data, HasSubstr("shutdown"));
  });
  feed.Shutdown();
  reader.join();
  EXPECT_EQ(feed.Watch(AnEpisode().info.id()).status().code(),
            absl::StatusCode::kUnavailable);
  run.Step(0, 3);  // the session goes on
  EXPECT_EQ(run.watched_steps(), 0);
}

TEST(EpisodeFeedTest, AStepEventCarriesABoundedNumberOfGenericValues) {
  // A generic observation may hold any number of names the model does not
  // read; the event every watcher queues carries the first 64.
  EpisodeFeed feed;
  Metrics metrics;
  std::unique_ptr<SessionObserver> observer =
      feed.NewObserver(metrics.NewSessionObserver());
  v1::SessionInfo info;
  info.set_episode_id("generic");
  const std::atomic<bool>* flag = observer->WatchFlag(info);
  ASSERT_NE(flag, nullptr);
  absl::StatusOr<std::unique_ptr<FeedWatcher>> watcher = feed.Watch("generic");
  ASSERT_TRUE(watcher.ok()) << watcher.status();
  v1::Observation o;
  for (int i = 0; i < 10'000; ++i) {
    (*o.mutable_generic()->mutable_numeric())["value_" + std::to_string(i)] = i;
  }
  v1::StepResult step;
  observer->OnWatchedStep(info, o, step);
  std::vector<FeedEvent> events;
  ASSERT_TRUE((*watcher)->Next(kWait, &events));
  ASSERT_EQ(Types(events), (std::vector<std::string>{"snapshot", "step"}));
  const Json data = Json::parse(*events[1].data);
  EXPECT_EQ(data["numeric"].size(), 64u);
  EXPECT_EQ(data["numericOmitted"], 10'000 - 64);
  EXPECT_LT(events[1].data->size(), 4096u);
  observer->OnSessionClosed(info);
}

}  // namespace
}  // namespace wentwrong::service
