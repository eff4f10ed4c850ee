// The soak's mix in RunLoad against a real server on a local port: idle
// clients evicted and told why, every misbehaviour answered with its
// error, reconnecting robots' reopened episodes complete, interval reports.
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "clients/cpp/load_generator.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "service/server.h"
#include "tests/service/test_models.h"

namespace wentwrong::client {
namespace {

using ::testing::Each;
using ::testing::Gt;
using ::testing::Pair;

const std::vector<Episode>& Episodes() {
  return wentwrong::testing::SampleEpisodes().episodes;
}

class LoadMixTest : public ::testing::Test {
 protected:
  void SetUp() override {
    service::ServerOptions options;
    options.grpc_address = "127.0.0.1:0";
    options.http_address = "";
    options.models = wentwrong::testing::TestModelRoot();
    options.idle_timeout_s = 0.5;
    server_ = std::make_unique<service::Server>(options);
    absl::StatusOr<service::Server::Ports> ports = server_->Start();
    ASSERT_TRUE(ports.ok()) << ports.status();
    target_ = absl::StrCat("127.0.0.1:", ports->grpc);
  }

  LoadOptions Mix() const {
    LoadOptions load;
    load.robots = 10;
    load.rate_hz = 100;  // episodes of 1 to 4 s, so that reopened ones end
    load.duration_seconds = 12;
    load.channels = 2;
    load.engines = {"hmm", "crf-arow"};
    load.idle_fraction = 0.1;
    load.misbehave_fraction = 0.1;
    load.reconnect_fraction = 0.3;
    load.mix.misbehave_pause_seconds = 0;
    load.mix.not_reading_seconds = 1;
    load.mix.give_up_seconds = 20;
    return load;
  }

  std::unique_ptr<service::Server> server_;
  std::string target_;
};

TEST_F(LoadMixTest, EveryMixedInClientGetsWhatItShould) {
  LoadOptions load = Mix();
  std::vector<LoadInterval> intervals;
  load.report_every_seconds = 2;
  load.on_interval = [&](const LoadInterval& i) { intervals.push_back(i); };
  absl::StatusOr<LoadReport> report = RunLoad(target_, Episodes(), load);
  ASSERT_TRUE(report.ok()) << report.status();

  EXPECT_EQ(report->unexpected(), 0u)
      << ::testing::PrintToString(report->error_examples)
      << ::testing::PrintToString(report->mix.unexpected_examples);
  EXPECT_GT(report->mix.idle_streams, 0u);
  EXPECT_EQ(report->mix.idle_told_why, report->mix.idle_streams);
  EXPECT_EQ(report->mix.misbehaved.size(), Misbehaviours().size());
  EXPECT_THAT(report->mix.misbehaved, Each(Pair(::testing::_, Gt(0u))));
  EXPECT_GT(report->reconnects, 0u);
  EXPECT_GT(report->reconnects_checked, 0u);
  EXPECT_EQ(report->resumed, 0u);
  EXPECT_GT(report->episodes_completed, 0u);

  ASSERT_GE(intervals.size(), 4u);
  for (size_t i = 0; i < intervals.size(); ++i) {
    EXPECT_GT(intervals[i].answered, 0u) << "interval " << i;
    EXPECT_LE(intervals[i].latency_p50_seconds,
              intervals[i].latency_p99_seconds);
    // At most the 8 robots (10 but the idle and the misbehaving client).
    EXPECT_LE(intervals[i].open_streams, 8);
    if (i > 0) {
      EXPECT_GT(intervals[i].t_seconds, intervals[i - 1].t_seconds);
      EXPECT_GE(intervals[i].mix.idle_streams,
                intervals[i - 1].mix.idle_streams);
    }
  }
  // The intervals' answers are the run's, but for those after the last.
  uint64_t answered = 0;
  for (const LoadInterval& i : intervals) answered += i.answered;
  EXPECT_LE(answered, report->observations_answered);
}

TEST_F(LoadMixTest, ReconnectingRobotsResumeAndGetEveryAnswerOnce) {
  LoadOptions load = Mix();
  load.idle_fraction = 0;
  load.misbehave_fraction = 0;
  load.reconnect_fraction = 0.5;
  load.resume = true;
  load.duration_seconds = 8;
  absl::StatusOr<LoadReport> report = RunLoad(target_, Episodes(), load);
  ASSERT_TRUE(report.ok()) << report.status();
  EXPECT_EQ(report->unexpected(), 0u)
      << ::testing::PrintToString(report->error_examples);
  EXPECT_GT(report->reconnects, 0u);
  EXPECT_EQ(report->resumed, report->reconnects);
  EXPECT_EQ(report->resume_refused, 0u);  // no reload: one version
  EXPECT_GT(report->reconnects_checked, 0u);
  EXPECT_EQ(report->reconnect_failures, 0u);
}

TEST_F(LoadMixTest, MixOptionsOutOfRangeAreNamed) {
  LoadOptions bad = Mix();
  bad.idle_fraction = 1.5;
  EXPECT_THAT(RunLoad(target_, Episodes(), bad).status().message(),
              ::testing::HasSubstr("idle_fraction"));
  bad = Mix();
  bad.idle_fraction = 0.5;
  bad.misbehave_fraction = 0.5;
  EXPECT_THAT(RunLoad(target_, Episodes(), bad).status().message(),
              ::testing::HasSubstr("leave none of 10 robots"));
  bad = Mix();
  bad.report_every_seconds = -1;
  EXPECT_THAT(RunLoad(target_, Episodes(), bad).status().message(),
              ::testing::HasSubstr("report_every_seconds"));
  std::vector<std::vector<v1::RawSample>> raw(Episodes().size());
  EXPECT_THAT(RunRawLoad(target_, Episodes(), raw, Mix()).status().message(),
              ::testing::HasSubstr("reconnect_fraction"));
}

}  // namespace
}  // namespace wentwrong::client
