// GET /v1/history/summary and gRPC SummarizeHistory through a real server
// that records into an SQLite store: the counts of streamed episodes, a
// correction moving an episode from waiting to corrected, every bad
// parameter answered 400 naming it, the bucket and row bounds, and the
// token scope (read) the listing needs.
#include <chrono>
#include <filesystem>
#include <string>
#include <thread>

#include "gmock/gmock.h"
#include "google/protobuf/util/json_util.h"
#include "gtest/gtest.h"
#include "tests/engine/data/test_episodes.h"
#include "tests/service/server_test_util.h"
#include "tests/service/test_models.h"

// Last: the <resolv.h> it includes defines _res, which Eigen uses.
#include <httplib.h>

namespace wentwrong::testing {
namespace {

using ::testing::HasSubstr;

constexpr char kTokens[] =
    "robot    robot-secret-0123456789    stream\n"
    "viewer   viewer-secret-0123456789   read\n"
    "operator operator-secret-0123456789 read,label\n";

struct Fixture {
  std::unique_ptr<service::Server> server;
  int http_port = 0;
};

// A server with a store that has recorded `episodes` sample episodes, the
// first of robot arm-1, the others of arm-2; with `tokens`, it checks
// kTokens (and records nothing: the streams would need a token).
Fixture StartRecorded(const std::filesystem::path& dir, int episodes,
                      bool tokens = false, uint32_t max_buckets = 500,
                      uint32_t max_rows = 2000) {
  std::filesystem::create_directories(dir);
  WriteText(dir / "tokens", kTokens);
  service::ServerOptions options = InProcessOptions();
  options.store.url = "sqlite:" + (dir / "episodes.db").string();
  options.store.retry_seconds = 0.05;
  options.store.summary_max_buckets = max_buckets;
  options.store.summary_max_rows = max_rows;
  if (tokens) options.tokens_file = dir / "tokens";
  options.http_address = "127.0.0.1:0";
  Fixture f;
  f.server = std::make_unique<service::Server>(options);
  absl::StatusOr<service::Server::Ports> ports = f.server->Start();
  EXPECT_TRUE(ports.ok()) << ports.status();
  if (!ports.ok()) return f;
  f.http_port = ports->http;
  auto stub = v1::AnomalyService::NewStub(f.server->InProcessChannel());
  for (int i = 0; i < episodes; ++i) {
    std::vector<v1::EpisodeRequest> requests =
        EpisodeStream(SampleEpisodes().episodes.at(static_cast<size_t>(i)));
    requests.front().mutable_start()->set_robot_id(i == 0 ? "arm-1" : "arm-2");
    requests.front().mutable_start()->set_site("lab");
    EXPECT_TRUE(RunStream(*stub, requests).status.ok());
  }
  const auto wanted = static_cast<uint64_t>(episodes);
  for (int i = 0; i < 6000 && f.server->recorder()->counts().recorded < wanted;
       ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  EXPECT_EQ(f.server->recorder()->counts().recorded, wanted);
  return f;
}

httplib::Headers Bearer(const std::string& token) {
  return {{"Authorization", "Bearer " + token}};
}

v1::HistorySummaryResponse Parse(const std::string& json) {
  v1::HistorySummaryResponse out;
  EXPECT_TRUE(google::protobuf::util::JsonStringToMessage(json, &out).ok())
      << json;
  return out;
}

TEST(HistorySummaryTest, CountsTheRecordedEpisodesAndACorrection) {
  Fixture f = StartRecorded(FreshDir(), 3);
  ASSERT_NE(f.http_port, 0);
  httplib::Client http("127.0.0.1", f.http_port);
  const httplib::Headers viewer;
  auto answer = http.Get("/v1/history/summary?bucket=1h&robots=5", viewer);
  ASSERT_TRUE(answer);
  ASSERT_EQ(answer->status, 200) << answer->body;
  v1::HistorySummaryResponse s = Parse(answer->body);
  EXPECT_EQ(s.episodes(), 3u);
  EXPECT_EQ(s.waiting(), 3u);
  EXPECT_EQ(s.labelled(), 0u);
  EXPECT_EQ(s.bucket_seconds(), 3600u);
  uint32_t counted = 0;
  for (const auto& c : s.counts()) counted += c.episodes();
  EXPECT_EQ(counted, 3u);
  ASSERT_EQ(s.worst_robots_size(), 2);
  EXPECT_EQ(s.worst_robots(0).episodes() + s.worst_robots(1).episodes(), 3u);

  // A correction: the episode is labelled, corrected, no longer waiting.
  const std::string id = SampleEpisodes().episodes.at(0).info.id();
  auto feedback =
      http.Post("/v1/history/" + id + "/feedback",
                R"({"cause":"SLIP","note":"slid out"})", "application/json");
  ASSERT_TRUE(feedback);
  ASSERT_EQ(feedback->status, 200) << feedback->body;
  s = Parse(http.Get("/v1/history/summary?robot=arm-1", viewer)->body);
  EXPECT_EQ(s.episodes(), 1u);
  EXPECT_EQ(s.labelled(), 1u);
  EXPECT_EQ(s.corrected(), 1u);
  EXPECT_EQ(s.waiting(), 0u);
  ASSERT_EQ(s.counts_size(), 1);
  EXPECT_EQ(s.counts(0).key(), "SLIP");
  s = Parse(http.Get("/v1/history/summary?by=robot", viewer)->body);
  for (const auto& c : s.counts()) EXPECT_THAT(c.key(), HasSubstr("arm-"));

  // The same through gRPC.
  auto stub = v1::AnomalyService::NewStub(f.server->InProcessChannel());
  grpc::ClientContext context;
  v1::HistorySummaryRequest request;
  request.set_robot_id("arm-2");
  v1::HistorySummaryResponse grpc_answer;
  ASSERT_TRUE(stub->SummarizeHistory(&context, request, &grpc_answer).ok());
  EXPECT_EQ(grpc_answer.episodes(), 2u);
  EXPECT_EQ(grpc_answer.waiting(), 2u);
  f.server->Shutdown();
}

TEST(HistorySummaryTest, BadParametersAre400NamingThem) {
  Fixture f = StartRecorded(FreshDir(), 0, /*tokens=*/true,
                            /*max_buckets=*/48, /*max_rows=*/20);
  ASSERT_NE(f.http_port, 0);
  httplib::Client http("127.0.0.1", f.http_port);
  const httplib::Headers viewer = Bearer("viewer-secret-0123456789");
  for (const auto& [query, name] :
       std::vector<std::pair<std::string, std::string>>{
           {"since=yesterday", "since"},
           {"until=soon", "until"},
           {"since=1e300", "since"},  // no overflow: refused
           {"until=-5", "until"},
           {"since=10000-01-01T00:00:00Z", "since"},
           {"since=2000&until=1000", "since"},
           {"bucket=0", "bucket"},
           {"bucket=1.5", "bucket"},
           {"bucket=fast", "bucket"},
           {"bucket=60", "--history-summary-max-buckets"},  // 1440 buckets
           {"by=colour", "by"},
           {"robots=none", "robots"},
           {"robots=0", "robots"},
           {"robots=21", "--history-summary-max-rows"}}) {
    auto answer = http.Get("/v1/history/summary?" + query, viewer);
    ASSERT_TRUE(answer);
    EXPECT_EQ(answer->status, 400) << query;
    EXPECT_THAT(answer->body, HasSubstr(name)) << query;
    EXPECT_THAT(answer->body, HasSubstr("INVALID_ARGUMENT")) << query;
  }
  // The listing refuses times out of range the same way.
  EXPECT_EQ(http.Get("/v1/history?since=1e300", viewer)->status, 400);
  // gRPC's times are checked too.
  auto stub = v1::AnomalyService::NewStub(f.server->InProcessChannel());
  grpc::ClientContext context;
  context.AddMetadata("authorization", "Bearer viewer-secret-0123456789");
  v1::HistorySummaryRequest request;
  request.set_since_us(INT64_MIN);
  request.set_until_us(INT64_MAX);
  v1::HistorySummaryResponse ignored;
  const grpc::Status status =
      stub->SummarizeHistory(&context, request, &ignored);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(status.error_message(), HasSubstr("since"));
  // At the bound: 48 buckets of 30 minutes.
  EXPECT_EQ(http.Get("/v1/history/summary?bucket=30m", viewer)->status, 200);
  EXPECT_EQ(http.Get("/v1/history/summary?bucket=1d&since=1", viewer)->status,
            400);
  f.server->Shutdown();
}

TEST(HistorySummaryTest, NeedsTheReadScope) {
  Fixture f = StartRecorded(FreshDir(), 0, /*tokens=*/true);
  ASSERT_NE(f.http_port, 0);
  httplib::Client http("127.0.0.1", f.http_port);
  auto none = http.Get("/v1/history/summary");
  ASSERT_TRUE(none);
  EXPECT_EQ(none->status, 401);
  EXPECT_EQ(none->get_header_value("WWW-Authenticate"), "Bearer");
  auto robot =
      http.Get("/v1/history/summary", Bearer("robot-secret-0123456789"));
  ASSERT_TRUE(robot);
  EXPECT_EQ(robot->status, 403);
  EXPECT_THAT(robot->body, HasSubstr("lacks scope 'read'"));
  auto viewer =
      http.Get("/v1/history/summary", Bearer("viewer-secret-0123456789"));
  ASSERT_TRUE(viewer);
  EXPECT_EQ(viewer->status, 200) << viewer->body;
  f.server->Shutdown();
}

}  // namespace
}  // namespace wentwrong::testing
