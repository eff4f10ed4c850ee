// RunLoad against a real server on a local port (service/server.h).
#include "clients/cpp/load_generator.h"

#include "absl/strings/str_cat.h"
#include "clients/cpp/tick_lateness.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "service/server.h"
#include "tests/sanitizer_build.h"
#include "tests/service/test_models.h"

namespace wentwrong::client {
namespace {

using ::testing::HasSubstr;

// Under ThreadSanitizer (ten times slower) the same ticks over a longer
// run, so that the counts below still hold.
constexpr double kSlow = wentwrong::testing::kThreadSanitizer ? 4 : 1;

const std::vector<Episode>& Episodes() {
  return wentwrong::testing::SampleEpisodes().episodes;
}

std::unique_ptr<service::Server> StartServer(int* port) {
  service::ServerOptions options;
  options.grpc_address = "127.0.0.1:0";
  options.http_address = "";
  options.models = wentwrong::testing::TestModelRoot();
  auto server = std::make_unique<service::Server>(options);
  absl::StatusOr<service::Server::Ports> ports = server->Start();
  if (!ports.ok()) return nullptr;
  *port = ports->grpc;
  return server;
}

// A paced run sends one observation per robot and tick: robots x rate x
// duration of them. The pacing threads run every tick that falls due
// before the end, however late, so on a loaded machine only the last few
// may be lost: at least 90 % go out. Answers written near the end may
// come after it and are not counted: at least 80 % are answered.
void ExpectPacedCounts(const LoadReport& r, const LoadOptions& o) {
  const double due = o.robots * o.rate_hz * o.duration_seconds;
  EXPECT_LE(r.observations_sent, static_cast<uint64_t>(due));
  EXPECT_GE(r.observations_sent, static_cast<uint64_t>(0.9 * due));
  EXPECT_GE(r.observations_answered, static_cast<uint64_t>(0.8 * due));
  EXPECT_LE(r.observations_answered, r.observations_sent);
  EXPECT_LE(r.ticks, static_cast<uint64_t>(due));
  EXPECT_GE(r.ticks, r.observations_sent);
  EXPECT_LE(r.tick_lateness_p50_seconds, r.tick_lateness_p99_seconds);
  EXPECT_LE(r.tick_lateness_p99_seconds, r.tick_lateness_max_seconds);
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
  load.rate_hz = 20 / kSlow;
  load.duration_seconds = 1 * kSlow;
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
  ExpectPacedCounts(*report, load);
}

TEST(LoadGeneratorTest, SeveralPacingThreadsTickEveryRobotAtItsRate) {
  int port = 0;
  auto server = StartServer(&port);
  ASSERT_NE(server, nullptr);
  LoadOptions load;
  load.robots = 7;
  load.pacing_threads = 3;  // 3, 2 and 2 robots
  load.rate_hz = 20 / kSlow;
  load.duration_seconds = 1 * kSlow;
  load.engines = {"crf-arow"};
  absl::StatusOr<LoadReport> report =
      RunLoad(absl::StrCat("127.0.0.1:", port), Episodes(), load);
  ASSERT_TRUE(report.ok()) << report.status();
  EXPECT_EQ(report->episodes_started, 7u);
  EXPECT_EQ(report->open_streams_at_end, 7);
  EXPECT_EQ(report->unexpected(), 0u)
      << ::testing::PrintToString(report->error_examples);
  ExpectPacedCounts(*report, load);
}

// Closed loop: unpaced, each robot keeps in_flight observations out. At a
// rate of one tick per 100 s a paced run would send one observation per
// robot in the run; the closed loop streams whole episodes.
TEST(LoadGeneratorTest, TheClosedLoopStreamsUnpaced) {
  int port = 0;
  auto server = StartServer(&port);
  ASSERT_NE(server, nullptr);
  LoadOptions load;
  load.robots = 2;
  load.in_flight = 3;
  load.rate_hz = 0.01;
  load.duration_seconds = 2 * kSlow;
  load.engines = {"crf-arow"};
  absl::StatusOr<LoadReport> report =
      RunLoad(absl::StrCat("127.0.0.1:", port), Episodes(), load);
  ASSERT_TRUE(report.ok()) << report.status();
  EXPECT_EQ(report->unexpected(), 0u)
      << ::testing::PrintToString(report->error_examples);
  EXPECT_GE(report->episodes_completed, 1u);
  EXPECT_GT(report->episodes_started, 2u);  // the next streams opened
  EXPECT_GT(report->observations_answered, 100u);
  EXPECT_LE(report->observations_answered, report->observations_sent);
  EXPECT_EQ(report->ticks, 0u);  // no pacing
  EXPECT_EQ(report->skipped_ticks, 0u);
}

TEST(TickLatenessTest, QuantilesToTheirBucketAndTheExactMaximum) {
  TickLateness lateness;
  for (int i = 0; i < 50; ++i) lateness.Add(0);
  for (int i = 0; i < 49; ++i) lateness.Add(1e-3);
  lateness.Add(10e-3);
  TickLateness other;
  other.Merge(lateness);
  EXPECT_EQ(other.count(), 100u);
  EXPECT_EQ(other.Quantile(0.25), 0);
  EXPECT_NEAR(other.Quantile(0.5), 1e-3, 0.1e-3);
  EXPECT_NEAR(other.Quantile(0.98), 1e-3, 0.1e-3);
  EXPECT_NEAR(other.Quantile(0.99), 10e-3, 1e-3);
  EXPECT_EQ(other.max_seconds(), 10e-3);
  EXPECT_EQ(TickLateness().Quantile(0.99), 0);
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
  bad = LoadOptions{};
  bad.in_flight = bad.max_queued_writes + 2;
  EXPECT_THAT(RunLoad("127.0.0.1:1", Episodes(), bad).status().message(),
              HasSubstr("in_flight"));
  bad = LoadOptions{};
  bad.pacing_threads = 0;
  EXPECT_THAT(RunLoad("127.0.0.1:1", Episodes(), bad).status().message(),
              HasSubstr("pacing_threads"));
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
