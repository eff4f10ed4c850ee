// RunLoad against a real server on a local port (service/server.h).
#include "clients/cpp/load_generator.h"

#include "absl/strings/str_cat.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "service/server.h"
#include "tests/service/test_models.h"

namespace wentwrong::client {
namespace {

using ::testing::HasSubstr;

const std::vector<Episode>& Episodes() {
  return wentwrong::testing::SampleEpisodes().episodes;
}

TEST(LoadGeneratorTest, RobotsStreamAndEveryObservationIsTimed) {
  service::ServerOptions options;
  options.grpc_address = "127.0.0.1:0";
  options.http_address = "";
  options.models = wentwrong::testing::TestModelRoot();
  service::Server server(options);
  absl::StatusOr<service::Server::Ports> ports = server.Start();
  ASSERT_TRUE(ports.ok()) << ports.status();

  LoadOptions load;
  load.robots = 3;
  load.rate_hz = 20;
  load.duration_seconds = 1;
  load.channels = 2;
  load.engines = {"lstm", "crf-arow"};
  int starts = 0, ends = 0, open_at_end = -1;
  load.on_start = [&] { ++starts; };
  load.on_end = [&](int open) {
    ++ends;
    open_at_end = open;
  };
  absl::StatusOr<LoadReport> report =
      RunLoad(absl::StrCat("127.0.0.1:", ports->grpc), Episodes(), load);
  ASSERT_TRUE(report.ok()) << report.status();
  EXPECT_EQ(starts, 1);
  EXPECT_EQ(ends, 1);
  EXPECT_EQ(report->open_streams_at_end, open_at_end);
  EXPECT_EQ(report->open_streams_at_end, 3);  // episodes outlast 1 s
  EXPECT_EQ(report->episodes_started, 3u);
  EXPECT_GT(report->observations_sent, 0u);
  EXPECT_GT(report->observations_answered, 0u);
  EXPECT_LE(report->observations_answered, report->observations_sent);
  EXPECT_EQ(report->request_errors, 0u);
  EXPECT_EQ(report->stream_errors, 0u)
      << ::testing::PrintToString(report->error_examples);
  EXPECT_GT(report->latency_p50_seconds, 0);
  EXPECT_LE(report->latency_p50_seconds, report->latency_p99_seconds);
  EXPECT_LE(report->latency_p99_seconds, report->latency_max_seconds);
  EXPECT_GT(report->observations_per_second, 0);
}

TEST(LoadGeneratorTest, OptionsOutOfRangeAreNamed) {
  LoadOptions bad;
  bad.robots = 0;
  EXPECT_THAT(RunLoad("127.0.0.1:1", Episodes(), bad).status().message(),
              HasSubstr("robots"));
  bad = LoadOptions{};
  bad.rate_hz = 0;
  EXPECT_THAT(RunLoad("127.0.0.1:1", Episodes(), bad).status().message(),
              HasSubstr("rate_hz"));
  bad = LoadOptions{};
  bad.channels = 0;
  EXPECT_THAT(RunLoad("127.0.0.1:1", Episodes(), bad).status().message(),
              HasSubstr("channels"));
  EXPECT_THAT(RunLoad("127.0.0.1:1", {}, LoadOptions{}).status().message(),
              HasSubstr("no episodes"));
}

TEST(LoadGeneratorTest, NoServerIsUnavailable) {
  LoadOptions options;
  options.connect_timeout_seconds = 0.2;
  absl::StatusOr<LoadReport> report =
      RunLoad("127.0.0.1:1", Episodes(), options);
  EXPECT_EQ(report.status().code(), absl::StatusCode::kUnavailable);
  EXPECT_THAT(report.status().message(), HasSubstr("127.0.0.1:1"));
}

}  // namespace
}  // namespace wentwrong::client
