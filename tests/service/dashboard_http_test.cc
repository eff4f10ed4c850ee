// The dashboard's HTTP endpoints on a Server with a free HTTP port: the
// episode list, the server-sent events of a stream running through the
// real gRPC server (read with httplib's client), recent identifications
// and the page's static files.
#include <chrono>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "nlohmann/json.hpp"
#include "service/server.h"
#include "tests/service/server_test_util.h"
#include "tests/service/test_models.h"

// Last: the <resolv.h> it includes defines _res, which Eigen uses.
#include <httplib.h>

namespace wentwrong::testing {
namespace {

namespace fs = std::filesystem;
using Json = nlohmann::json;
using ::testing::HasSubstr;
using ::testing::StartsWith;

struct SseEvent {
  std::string type;
  Json data;
};

// "event: T\ndata: D\n\n" blocks; comment lines (": ...") skipped.
std::vector<SseEvent> ParseSse(const std::string& text) {
  std::vector<SseEvent> events;
  for (absl::string_view block : absl::StrSplit(text, "\n\n")) {
    SseEvent event;
    bool has_data = false;
    for (absl::string_view line : absl::StrSplit(block, '\n')) {
      if (absl::StartsWith(line, "event: "))
        event.type = std::string(line.substr(7));
      if (absl::StartsWith(line, "data: ")) {
        event.data = Json::parse(std::string(line.substr(6)));
        has_data = true;
      }
    }
    if (has_data) events.push_back(std::move(event));
  }
  return events;
}

class DashboardHttpTest : public ::testing::Test {
 protected:
  void Start(service::ServerOptions options) {
    options.http_address = "127.0.0.1:0";
    server_ = std::make_unique<service::Server>(options);
    absl::StatusOr<service::Server::Ports> ports = server_->Start();
    ASSERT_TRUE(ports.ok()) << ports.status();
    port_ = ports->http;
    client_ = std::make_unique<httplib::Client>("127.0.0.1", port_);
    stub_ = v1::AnomalyService::NewStub(server_->InProcessChannel());
  }
  void SetUp() override { Start(InProcessOptions()); }

  std::unique_ptr<service::Server> server_;
  int port_ = 0;
  std::unique_ptr<httplib::Client> client_;
  std::unique_ptr<v1::AnomalyService::Stub> stub_;
};

TEST_F(DashboardHttpTest, EventsOfAStreamAsItRuns) {
  const Episode& episode = SampleEpisodes().episodes.at(1);
  const std::vector<v1::EpisodeRequest> requests = EpisodeStream(episode);
  const size_t half = requests.size() / 2;

  grpc::ClientContext context;
  auto stream = stub_->StreamEpisode(&context);
  std::thread reader([&] {
    v1::EpisodeResponse response;
    while (stream->Read(&response)) {
    }
  });
  for (size_t i = 0; i < half; ++i) ASSERT_TRUE(stream->Write(requests[i]));
  // The session is listed once Start has been answered.
  Json listed;
  for (int i = 0; i < 2000; ++i) {
    httplib::Result res = client_->Get("/v1/episodes");
    ASSERT_TRUE(res);
    ASSERT_EQ(res->status, 200);
    EXPECT_THAT(res->get_header_value("Content-Type"),
                StartsWith("application/json"));
    listed = Json::parse(res->body);
    if (!listed["episodes"].empty()) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  ASSERT_EQ(listed["episodes"].size(), 1u);
  EXPECT_EQ(listed["episodes"][0]["episodeId"], episode.info.id());

  std::string text;
  std::string content_type;
  std::thread watcher([&] {
    httplib::Client sse("127.0.0.1", port_);
    sse.set_read_timeout(10, 0);
    httplib::Result res = sse.Get(
        "/v1/episodes/" + episode.info.id() + "/events",
        [&](const httplib::Response& response) {
          content_type = response.get_header_value("Content-Type");
          return response.status == 200;
        },
        [&](const char* data, size_t length) {
          text.append(data, length);
          return true;
        });
    EXPECT_TRUE(res);
  });
  // Send the rest once the watcher is on.
  for (int i = 0; i < 2000 && server_->feed().watchers() == 0; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  ASSERT_EQ(server_->feed().watchers(), 1u);
  for (size_t i = half; i < requests.size(); ++i) {
    ASSERT_TRUE(stream->Write(requests[i]));
  }
  stream->WritesDone();
  reader.join();
  ASSERT_TRUE(stream->Finish().ok());
  watcher.join();

  EXPECT_EQ(content_type, "text/event-stream");
  const std::vector<SseEvent> events = ParseSse(text);
  ASSERT_GE(events.size(), 3u) << text;
  EXPECT_EQ(events.front().type, "snapshot");
  const uint32_t first = events.front().data["steps"];
  EXPECT_GT(first, 0u);
  uint32_t next = first;
  int final_verdicts = 0;
  for (const SseEvent& e : events) {
    if (e.type == "step") {
      EXPECT_EQ(e.data["step"], next++);
      EXPECT_TRUE(e.data.contains("force"));
      EXPECT_TRUE(e.data.contains("sound"));
    }
    if (e.type == "identification" && e.data["trigger"] == "TRIGGER_END") {
      ++final_verdicts;
      EXPECT_FALSE(e.data["cause"].get<std::string>().empty());
      EXPECT_TRUE(e.data.contains("evidence"));
      EXPECT_TRUE(e.data.contains("onsetT"));
    }
  }
  EXPECT_EQ(next, episode.steps.size());
  EXPECT_EQ(final_verdicts, 1);
  EXPECT_EQ(events.back().type, "end");

  httplib::Result recent = client_->Get("/v1/identifications");
  ASSERT_TRUE(recent);
  const Json ids = Json::parse(recent->body)["identifications"];
  ASSERT_FALSE(ids.empty());
  EXPECT_EQ(ids[0]["episodeId"], episode.info.id());
  EXPECT_EQ(ids[0]["trigger"], "END");
  httplib::Result after = client_->Get("/v1/episodes");
  ASSERT_TRUE(after);
  EXPECT_EQ(after->body, R"({"episodes":[]})");
}

TEST_F(DashboardHttpTest, EventsOfNoRunningEpisodeAre404) {
  httplib::Result res = client_->Get("/v1/episodes/absent/events");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 404);
  EXPECT_THAT(res->body, HasSubstr("NOT_FOUND"));
  EXPECT_THAT(res->body, HasSubstr("absent"));
}

TEST_F(DashboardHttpTest, AWatcherThatHangsUpIsReleased) {
  const Episode& episode = SampleEpisodes().episodes.at(0);
  const std::vector<v1::EpisodeRequest> requests = EpisodeStream(episode);
  grpc::ClientContext context;
  auto stream = stub_->StreamEpisode(&context);
  std::thread reader([&] {
    v1::EpisodeResponse response;
    while (stream->Read(&response)) {
    }
  });
  ASSERT_TRUE(stream->Write(requests[0]));
  for (int i = 0; i < 2000 && server_->feed().Active().empty(); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  ASSERT_EQ(server_->feed().Active().size(), 1u);
  {
    httplib::Client sse("127.0.0.1", port_);
    std::string text;
    // Reads the snapshot, then hangs up.
    sse.Get("/v1/episodes/" + episode.info.id() + "/events",
            [&](const char* data, size_t length) {
              text.append(data, length);
              return text.find("\n\n") == std::string::npos;
            });
    EXPECT_THAT(text, StartsWith("event: snapshot\n"));
  }
  // The server notices at its next write (a step or a keepalive).
  for (size_t i = 1; i < requests.size() && server_->feed().watchers() > 0;
       ++i) {
    ASSERT_TRUE(stream->Write(requests[i]));
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  for (int i = 0; i < 3000 && server_->feed().watchers() > 0; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  EXPECT_EQ(server_->feed().watchers(), 0u);
  context.TryCancel();
  reader.join();
  (void)stream->Finish();
}

TEST_F(DashboardHttpTest, ServesThePageAndRefusesPathsOutsideItsFolder) {
  const fs::path root =
      fs::temp_directory_path() /
      absl::StrFormat("dashboard-http-test-%d", static_cast<int>(getpid()));
  fs::remove_all(root);
  fs::create_directories(root / "page");
  std::ofstream(root / "page" / "index.html") << "<html>dashboard</html>\n";
  std::ofstream(root / "page" / "app.js") << "console.log(1);\n";
  std::ofstream(root / "secret.txt") << "not to be served\n";
  service::ServerOptions options = InProcessOptions();
  options.dashboard_dir = root / "page";
  Start(options);

  httplib::Result index = client_->Get("/");
  ASSERT_TRUE(index);
  EXPECT_EQ(index->status, 200);
  EXPECT_THAT(index->body, HasSubstr("dashboard"));
  EXPECT_THAT(index->get_header_value("Content-Type"), StartsWith("text/html"));
  httplib::Result script = client_->Get("/app.js");
  ASSERT_TRUE(script);
  EXPECT_EQ(script->status, 200);
  EXPECT_THAT(script->get_header_value("Content-Type"),
              HasSubstr("javascript"));
  for (const char* path : {"/../secret.txt", "/%2e%2e/secret.txt",
                           "/x/../../secret.txt", "/absent.js"}) {
    httplib::Result res = client_->Get(path);
    ASSERT_TRUE(res) << path;
    EXPECT_NE(res->status, 200) << path;
    EXPECT_THAT(res->body, ::testing::Not(HasSubstr("not to be served")))
        << path;
  }
  // The API is still answered beside the page.
  httplib::Result episodes = client_->Get("/v1/episodes");
  ASSERT_TRUE(episodes);
  EXPECT_EQ(episodes->status, 200);
  server_.reset();
  fs::remove_all(root);
}

}  // namespace
}  // namespace wentwrong::testing
