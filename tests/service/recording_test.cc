// wentwrongd records every episode it serves into its episode store: the
// whole stream (Start tags, steps as stepped, identifications, refusals,
// ending), Identify calls too, truncated at the per-episode cap without
// disturbing the stream, and a store that is not a database leaves the
// streams served and the episodes counted as not recorded. Then the
// history and feedback API over gRPC and HTTP, with the label scope.
#include <chrono>
#include <filesystem>
#include <string>
#include <thread>

#include "absl/strings/match.h"
#include "gmock/gmock.h"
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

service::ServerOptions StoreOptions(const std::filesystem::path& dir) {
  service::ServerOptions options = InProcessOptions();
  options.store.url = "sqlite:" + (dir / "episodes.db").string();
  options.store.retry_seconds = 0.05;
  return options;
}

std::vector<v1::EpisodeRequest> TaggedStream(const Episode& episode,
                                             const std::string& robot) {
  std::vector<v1::EpisodeRequest> requests = EpisodeStream(episode);
  v1::Start* start = requests.front().mutable_start();
  start->set_robot_id(robot);
  start->set_site("lab-2");
  (*start->mutable_labels())["gripper"] = "soft";
  return requests;
}

// Waits (up to a minute) until `n` episodes are written: a stream hands its
// recording over in its OnDone, after the client has its status.
void WaitRecorded(service::Server& server, uint64_t n) {
  for (int i = 0; i < 6000 && server.recorder()->counts().recorded < n; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ASSERT_EQ(server.recorder()->counts().recorded, n);
}

v1::GetHistoryResponse Get(v1::AnomalyService::Stub& stub,
                           const std::string& id,
                           grpc::Status* status = nullptr,
                           const std::string& token = "") {
  grpc::ClientContext context;
  if (!token.empty()) context.AddMetadata("authorization", "Bearer " + token);
  v1::GetHistoryRequest request;
  request.set_id(id);
  v1::GetHistoryResponse response;
  grpc::Status s = stub.GetHistory(&context, request, &response);
  if (status != nullptr) *status = s;
  EXPECT_TRUE(status != nullptr || s.ok()) << s.error_message();
  return response;
}

grpc::Status Feedback(v1::AnomalyService::Stub& stub, const std::string& id,
                      const std::string& cause, std::optional<double> onset,
                      const std::string& token = "",
                      v1::FeedbackResponse* out = nullptr) {
  grpc::ClientContext context;
  if (!token.empty()) context.AddMetadata("authorization", "Bearer " + token);
  v1::FeedbackRequest request;
  request.set_id(id);
  request.set_cause(cause);
  if (onset.has_value()) request.set_onset_seconds(*onset);
  request.set_note("checked on the camera");
  v1::FeedbackResponse response;
  grpc::Status status = stub.Feedback(&context, request, &response);
  if (out != nullptr) *out = response;
  return status;
}

TEST(RecordingTest, AStreamIsRecordedWhole) {
  const std::filesystem::path dir = FreshDir();
  std::unique_ptr<service::Server> server = StartServer(StoreOptions(dir));
  ASSERT_NE(server, nullptr);
  auto stub = v1::AnomalyService::NewStub(server->InProcessChannel());
  const Episode& episode = SampleEpisodes().episodes.at(1);
  StreamResult result = RunStream(*stub, TaggedStream(episode, "arm-3"));
  ASSERT_TRUE(result.status.ok()) << result.status.error_message();
  WaitRecorded(*server, 1);

  v1::GetHistoryResponse got = Get(*stub, episode.info.id());
  const v1::EpisodeRecord& record = got.record();
  EXPECT_EQ(record.start().robot_id(), "arm-3");
  EXPECT_EQ(record.start().site(), "lab-2");
  EXPECT_EQ(record.start().labels().at("gripper"), "soft");
  EXPECT_EQ(record.principal(), "anonymous");
  EXPECT_EQ(record.transport(), "stream");
  EXPECT_FALSE(record.session().model_version().empty());
  ASSERT_EQ(static_cast<size_t>(record.steps_size()), episode.steps.size());
  const auto steps = OfKind(result.responses, v1::EpisodeResponse::kStep);
  for (int i = 0; i < record.steps_size(); ++i) {
    EXPECT_EQ(record.steps(i).result().SerializeAsString(),
              steps[static_cast<size_t>(i)].step().SerializeAsString());
    EXPECT_EQ(record.steps(i).seq(), static_cast<uint64_t>(i + 2));
    EXPECT_EQ(record.steps(i).observation().t(),
              episode.steps[static_cast<size_t>(i)].observation().t());
  }
  const auto ids =
      OfKind(result.responses, v1::EpisodeResponse::kIdentification);
  ASSERT_EQ(record.identifications_size(), static_cast<int>(ids.size()));
  EXPECT_EQ(record.identifications(record.identifications_size() - 1)
                .SerializeAsString(),
            ids.back().SerializeAsString());
  EXPECT_EQ(record.requests_size(), 1);  // End
  EXPECT_EQ(record.ending().kind(), v1::RecordedEnding::KIND_COMPLETED);
  EXPECT_FALSE(record.truncated());
  EXPECT_EQ(got.entry().cause(), ids.back().identification().cause());
  EXPECT_EQ(got.entry().robot_id(), "arm-3");
  EXPECT_EQ(got.entry().steps(), episode.steps.size());
}

TEST(RecordingTest, RefusalsAndIdentifyCallsAreRecordedToo) {
  const std::filesystem::path dir = FreshDir();
  std::unique_ptr<service::Server> server = StartServer(StoreOptions(dir));
  ASSERT_NE(server, nullptr);
  auto stub = v1::AnomalyService::NewStub(server->InProcessChannel());
  const Episode& episode = SampleEpisodes().episodes.at(0);
  std::vector<v1::EpisodeRequest> requests = EpisodeStream(episode);
  // A step back in time is refused, and the session goes on.
  v1::EpisodeRequest back = requests[3];
  back.set_seq(1000);
  requests.insert(requests.begin() + 4, back);
  ASSERT_TRUE(RunStream(*stub, requests).status.ok());
  grpc::ClientContext context;
  v1::IdentifyRequest identify = EpisodeIdentifyRequest(episode);
  identify.mutable_start()->set_episode_id("called-once");
  v1::IdentifyResponse response;
  ASSERT_TRUE(stub->Identify(&context, identify, &response).ok());
  WaitRecorded(*server, 2);

  v1::GetHistoryResponse streamed = Get(*stub, episode.info.id());
  ASSERT_EQ(streamed.record().refusals_size(), 1);
  EXPECT_EQ(streamed.record().refusals(0).seq(), 1000u);
  EXPECT_EQ(static_cast<size_t>(streamed.record().steps_size()),
            episode.steps.size());
  v1::GetHistoryResponse called = Get(*stub, "called-once");
  EXPECT_EQ(called.record().transport(), "identify");
  EXPECT_EQ(static_cast<size_t>(called.record().steps_size()),
            episode.steps.size());
  EXPECT_EQ(called.entry().cause(),
            response.identifications().rbegin()->cause());
}

TEST(RecordingTest, PastTheCapTheRecordIsTruncatedAndTheStreamGoesOn) {
  const std::filesystem::path dir = FreshDir();
  service::ServerOptions options = StoreOptions(dir);
  options.recording.max_episode_bytes = 2048;
  std::unique_ptr<service::Server> server = StartServer(options);
  ASSERT_NE(server, nullptr);
  auto stub = v1::AnomalyService::NewStub(server->InProcessChannel());
  const Episode& episode = SampleEpisodes().episodes.at(1);
  StreamResult result = RunStream(*stub, EpisodeStream(episode));
  ASSERT_TRUE(result.status.ok());
  EXPECT_EQ(OfKind(result.responses, v1::EpisodeResponse::kStep).size(),
            episode.steps.size());
  WaitRecorded(*server, 1);
  v1::GetHistoryResponse got = Get(*stub, episode.info.id());
  EXPECT_TRUE(got.record().truncated());
  EXPECT_TRUE(got.entry().truncated());
  EXPECT_LT(static_cast<size_t>(got.record().steps_size()),
            episode.steps.size());
  EXPECT_GT(got.record().omitted_items(), 0u);
  // The verdict is kept whatever the cap, and the listing knows the length.
  EXPECT_GT(got.record().identifications_size(), 0);
  EXPECT_EQ(got.entry().steps(), episode.steps.size());
  EXPECT_TRUE(absl::StrContains(server->metrics().Serialize(),
                                "wentwrong_store_truncated_total 1"));
}

TEST(RecordingTest, StartTagsOverTheirLimitsAreRefusedNamingTheField) {
  const std::filesystem::path dir = FreshDir();
  std::unique_ptr<service::Server> server = StartServer(StoreOptions(dir));
  ASSERT_NE(server, nullptr);
  auto stub = v1::AnomalyService::NewStub(server->InProcessChannel());
  const Episode& episode = SampleEpisodes().episodes.at(0);
  std::vector<v1::EpisodeRequest> requests =
      TaggedStream(episode, std::string(service::kMaxRobotIdBytes + 1, 'r'));
  StreamResult result = RunStream(*stub, requests);
  EXPECT_EQ(result.status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(result.status.error_message(), HasSubstr("start.robot_id"));
  requests = TaggedStream(episode, "ok");
  for (size_t i = 0; i <= service::kMaxStartLabels; ++i) {
    (*requests.front().mutable_start()->mutable_labels())[std::to_string(i)] =
        "v";
  }
  result = RunStream(*stub, requests);
  EXPECT_EQ(result.status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(result.status.error_message(), HasSubstr("start.labels"));
}

TEST(RecordingTest, AStoreThatIsNotADatabaseLeavesStreamsServedAndCounts) {
  const std::filesystem::path dir = FreshDir();
  std::filesystem::create_directories(dir);
  WriteText(dir / "episodes.db", std::string(4096, 'q'));
  service::ServerOptions options = StoreOptions(dir);
  options.store.queue_episodes = 1;
  options.store_flush_timeout_s = 0.1;
  std::unique_ptr<service::Server> server = StartServer(options);
  ASSERT_NE(server, nullptr);
  auto stub = v1::AnomalyService::NewStub(server->InProcessChannel());
  for (int i = 0; i < 3; ++i) {
    StreamResult result =
        RunStream(*stub, EpisodeStream(SampleEpisodes().episodes.at(0)));
    EXPECT_TRUE(result.status.ok()) << result.status.error_message();
  }
  // The last stream hands its recording over in its OnDone.
  for (int i = 0; i < 6000 && server->recorder()->counts().dropped < 2; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  const std::string metrics = server->metrics().Serialize();
  EXPECT_TRUE(absl::StrContains(
      metrics, "wentwrong_store_dropped_total{reason=\"queue_full\"} 2"));
  EXPECT_TRUE(absl::StrContains(metrics, "wentwrong_store_up 0"));
  grpc::Status status;
  Get(*stub, "x", &status);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::UNAVAILABLE);
  EXPECT_THAT(status.error_message(), HasSubstr("not a database"));
}

TEST(HistoryTest, FeedbackIsCheckedThenStoredAndTheLatestWins) {
  const std::filesystem::path dir = FreshDir();
  std::filesystem::create_directories(dir);
  WriteText(dir / "tokens", kTokens);
  service::ServerOptions options = StoreOptions(dir);
  options.tokens_file = dir / "tokens";
  std::unique_ptr<service::Server> server = StartServer(options);
  ASSERT_NE(server, nullptr);
  auto stub = v1::AnomalyService::NewStub(server->InProcessChannel());
  const Episode& episode = SampleEpisodes().episodes.at(1);
  {
    grpc::ClientContext context;
    context.AddMetadata("authorization", "Bearer robot-secret-0123456789");
    auto stream = stub->StreamEpisode(&context);
    // Read while writing: the server stops reading while answers wait.
    std::thread reader([&] {
      v1::EpisodeResponse ignored;
      while (stream->Read(&ignored)) {
      }
    });
    for (const v1::EpisodeRequest& r : TaggedStream(episode, "arm-1")) {
      if (!stream->Write(r)) break;
    }
    stream->WritesDone();
    reader.join();
    const grpc::Status finished = stream->Finish();
    ASSERT_TRUE(finished.ok()) << finished.error_message();
  }
  WaitRecorded(*server, 1);
  const std::string id = episode.info.id();
  const std::string op = "operator-secret-0123456789";
  grpc::Status status;
  v1::GetHistoryResponse got = Get(*stub, id, &status, op);
  ASSERT_TRUE(status.ok()) << status.error_message();
  EXPECT_EQ(got.record().principal(), "robot");
  const double end = got.entry().duration_seconds();

  // Refused, each with its code, and nothing stored.
  EXPECT_EQ(Feedback(*stub, "no-such", "DIS", 1.0, op).error_code(),
            grpc::StatusCode::NOT_FOUND);
  status = Feedback(*stub, id, "not a name", 1.0, op);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(status.error_message(), HasSubstr("cause"));
  status = Feedback(*stub, id, "DIS", end + 5, op);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(status.error_message(), HasSubstr("onset_seconds"));
  status = Feedback(*stub, id, "DIS", 1.0, "viewer-secret-0123456789");
  EXPECT_EQ(status.error_code(), grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_THAT(status.error_message(), HasSubstr("label"));
  EXPECT_EQ(Get(*stub, id, &status, op).feedback_size(), 0);

  // Accepted: a class of the model, then a new cause; the latest wins.
  v1::FeedbackResponse answer;
  ASSERT_TRUE(Feedback(*stub, id, "DIS", 1.0, op, &answer).ok());
  EXPECT_EQ(answer.feedback().principal(), "operator");
  ASSERT_TRUE(Feedback(*stub, id, "SLIP", end / 2, op).ok());
  got = Get(*stub, id, &status, op);
  ASSERT_EQ(got.feedback_size(), 2);
  EXPECT_EQ(got.feedback(0).cause(), "DIS");
  EXPECT_EQ(got.entry().label().cause(), "SLIP");
  EXPECT_GE(got.feedback(1).at_us(), got.feedback(0).at_us());

  grpc::ClientContext context;
  context.AddMetadata("authorization", "Bearer viewer-secret-0123456789");
  v1::ListHistoryRequest list;
  list.set_labelled(v1::ListHistoryRequest::LABELLED_YES);
  list.set_robot_id("arm-1");
  v1::ListHistoryResponse listed;
  ASSERT_TRUE(stub->ListHistory(&context, list, &listed).ok());
  ASSERT_EQ(listed.episodes_size(), 1);
  EXPECT_EQ(listed.episodes(0).label().cause(), "SLIP");
}

TEST(HistoryTest, TheHttpEndpointsListGetAndTakeFeedback) {
  const std::filesystem::path dir = FreshDir();
  service::ServerOptions options = StoreOptions(dir);
  options.http_address = "127.0.0.1:0";
  auto server = std::make_unique<service::Server>(options);
  absl::StatusOr<service::Server::Ports> ports = server->Start();
  ASSERT_TRUE(ports.ok()) << ports.status();
  auto stub = v1::AnomalyService::NewStub(server->InProcessChannel());
  for (int i = 0; i < 3; ++i) {
    const Episode& episode =
        SampleEpisodes().episodes.at(static_cast<size_t>(i));
    ASSERT_TRUE(RunStream(*stub, TaggedStream(episode, i == 0 ? "a" : "b"))
                    .status.ok());
  }
  WaitRecorded(*server, 3);
  httplib::Client http("127.0.0.1", ports->http);
  auto listed = http.Get("/v1/history?robot=b&page_size=1");
  ASSERT_TRUE(listed);
  EXPECT_EQ(listed->status, 200) << listed->body;
  EXPECT_THAT(listed->body, HasSubstr("\"robotId\":\"b\""));
  EXPECT_THAT(listed->body, HasSubstr("nextPageToken"));
  EXPECT_EQ(http.Get("/v1/history?since=yesterday")->status, 400);
  EXPECT_EQ(http.Get("/v1/history?labelled=maybe")->status, 400);
  EXPECT_EQ(http.Get("/v1/history?page_size=100000")->status, 400);

  const std::string id = SampleEpisodes().episodes.at(0).info.id();
  auto one = http.Get("/v1/history/" + id);
  ASSERT_TRUE(one);
  EXPECT_EQ(one->status, 200);
  EXPECT_THAT(one->body, HasSubstr("\"steps\":["));
  EXPECT_EQ(http.Get("/v1/history/nobody")->status, 404);
  auto by_record = http.Get("/v1/history/%231");
  ASSERT_TRUE(by_record);
  EXPECT_EQ(by_record->status, 200) << by_record->body;

  auto bad =
      http.Post("/v1/history/" + id + "/feedback",
                R"({"cause":"LOC","onset_seconds":-1})", "application/json");
  EXPECT_EQ(bad->status, 400);
  EXPECT_THAT(bad->body, HasSubstr("onset_seconds"));
  auto junk =
      http.Post("/v1/history/" + id + "/feedback", "{", "application/json");
  EXPECT_EQ(junk->status, 400);
  auto good = http.Post("/v1/history/" + id + "/feedback",
                        R"({"cause":"LOC","onset_seconds":0.5,"note":"ok"})",
                        "application/json");
  ASSERT_TRUE(good);
  EXPECT_EQ(good->status, 200) << good->body;
  auto labelled = http.Get("/v1/history?labelled=true");
  EXPECT_THAT(labelled->body, HasSubstr("\"label\":{\"cause\":\"LOC\""));
  server->Shutdown();
}

TEST(HistoryTest, WithoutAStoreTheHistoryAnswersFailedPrecondition) {
  std::unique_ptr<service::Server> server = StartServer(InProcessOptions());
  ASSERT_NE(server, nullptr);
  auto stub = v1::AnomalyService::NewStub(server->InProcessChannel());
  grpc::Status status;
  Get(*stub, "x", &status);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_THAT(status.error_message(), HasSubstr("--no-store"));
}

}  // namespace
}  // namespace wentwrong::testing
