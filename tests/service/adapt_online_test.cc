// --adapt-online: an operator's correction updates a copy of crf-arow at
// once, as a new version the server reloads, so that the next identical
// episode gets the corrected verdict; a new cause name is left for
// `wentwrong promote`.
#include <chrono>
#include <filesystem>
#include <numeric>
#include <thread>

#include "engine/model/model_set.h"
#include "engine/train/train.h"
#include "gtest/gtest.h"
#include "service/server.h"
#include "tests/service/server_test_util.h"
#include "tests/service/test_models.h"
#include "wentwrong/v1/service.grpc.pb.h"

namespace wentwrong::testing {
namespace {

namespace fs = std::filesystem;

fs::path FreshDir() {
  const fs::path dir =
      fs::temp_directory_path() /
      ("ww_adapt_" + std::to_string(::getpid()) + "_" +
       ::testing::UnitTest::GetInstance()->current_test_info()->name());
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

// A set of crf-arow alone, so that its verdict is the answer.
void TrainArowSet(const fs::path& root) {
  const Dataset& training = TrainingEpisodes();
  std::vector<int> all(training.episodes.size());
  std::iota(all.begin(), all.end(), 0);
  TrainOptions options;
  options.params = {{"epochs", "5"}};
  absl::StatusOr<TrainResult> trained =
      train::TrainEngine(training, all, "crf-arow", options);
  ASSERT_TRUE(trained.ok()) << trained.status();
  absl::StatusOr<model::VersionWriter> writer =
      model::VersionWriter::Begin(root, "default");
  ASSERT_TRUE(writer.ok());
  ASSERT_TRUE(writer->Add(trained->bundle).ok());
  ASSERT_TRUE(writer->Commit().ok());
}

struct Adapting {
  fs::path dir;
  std::unique_ptr<service::Server> server;
  std::unique_ptr<v1::AnomalyService::Stub> stub;
};

Adapting Start() {
  Adapting a;
  a.dir = FreshDir();
  TrainArowSet(a.dir / "models");
  service::ServerOptions options = InProcessOptions();
  options.models = a.dir / "models";
  options.store.url = "sqlite:" + (a.dir / "episodes.db").string();
  options.store.retry_seconds = 0.05;
  options.adapt_online = true;
  a.server = StartServer(options);
  if (a.server != nullptr) {
    a.stub = v1::AnomalyService::NewStub(a.server->InProcessChannel());
  }
  return a;
}

std::string CauseAtEnd(v1::AnomalyService::Stub& stub, const Episode& e) {
  StreamResult result = RunStream(stub, EpisodeStream(e));
  EXPECT_TRUE(result.status.ok()) << result.status.error_message();
  std::string cause;
  for (const auto& r :
       OfKind(result.responses, v1::EpisodeResponse::kIdentification)) {
    if (r.identification().trigger() == v1::Identification::TRIGGER_END) {
      cause = r.identification().cause();
    }
  }
  return cause;
}

grpc::Status Feedback(v1::AnomalyService::Stub& stub, const std::string& id,
                      const std::string& cause, double onset) {
  v1::FeedbackRequest request;
  request.set_id(id);
  request.set_cause(cause);
  request.set_onset_seconds(onset);
  v1::FeedbackResponse response;
  grpc::Status status;
  // The recording reaches the store a moment after the stream ends.
  for (int i = 0; i < 500; ++i) {
    grpc::ClientContext context;
    status = stub.Feedback(&context, request, &response);
    if (status.error_code() != grpc::StatusCode::NOT_FOUND) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return status;
}

std::string Served(service::Server& server) {
  auto set = server.models().Find("default");
  return set.ok() ? (*set)->set.version : "";
}

TEST(AdaptOnlineTest, ACorrectedCauseChangesTheNextIdenticalEpisode) {
  Adapting a = Start();
  ASSERT_NE(a.server, nullptr);
  const std::string first_version = Served(*a.server);
  const Episode& episode = SampleEpisodes().episodes.at(0);
  const std::string before = CauseAtEnd(*a.stub, episode);
  ASSERT_FALSE(before.empty());
  // The operator says it was another of the set's causes, from a third of
  // the way in.
  const auto classes = (*a.server->models().Find("default"))->set.classes;
  std::string corrected;
  for (size_t c = 1; c < classes.size() && corrected.empty(); ++c) {
    if (classes[c] != before) corrected = classes[c];
  }
  const double onset =
      episode.steps[episode.steps.size() / 3].observation().t();
  const grpc::Status status =
      Feedback(*a.stub, episode.info.id(), corrected, onset);
  ASSERT_TRUE(status.ok()) << status.error_message();
  // The adapter reloads the new version before it counts it: wait for both.
  for (int i = 0; i < 1500 && (Served(*a.server) == first_version ||
                               a.server->adapter()->adapted() == 0);
       ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  const std::string adapted_version = Served(*a.server);
  ASSERT_NE(adapted_version, first_version) << "no adapted version served";
  EXPECT_EQ(a.server->adapter()->adapted(), 1u);

  EXPECT_EQ(CauseAtEnd(*a.stub, episode), corrected)
      << "served " << before << " before the correction";
  // The served version stays; the new one says where it came from.
  EXPECT_TRUE(fs::exists(a.dir / "models/default" / first_version));
  absl::StatusOr<model::ModelSetVersion> v =
      model::ReadVersion(a.dir / "models/default" / adapted_version);
  ASSERT_TRUE(v.ok()) << v.status();
  ASSERT_TRUE(v->fields.contains("adaptation"));
  EXPECT_NE(v->fields.at("adaptation").find("\"cause\":\"" + corrected + "\""),
            std::string::npos);
  EXPECT_NE(v->fields.at("adaptation").find(first_version), std::string::npos);
  a.server->Shutdown();
  fs::remove_all(a.dir);
}

TEST(AdaptOnlineTest, ANewCauseWaitsForPromote) {
  Adapting a = Start();
  ASSERT_NE(a.server, nullptr);
  const std::string first_version = Served(*a.server);
  const Episode& episode = SampleEpisodes().episodes.at(1);
  ASSERT_FALSE(CauseAtEnd(*a.stub, episode).empty());
  ASSERT_TRUE(Feedback(*a.stub, episode.info.id(), "SLIP", 1.0).ok());
  for (int i = 0; i < 1500 && a.server->adapter()->skipped() == 0; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  EXPECT_EQ(a.server->adapter()->skipped(), 1u);
  EXPECT_EQ(a.server->adapter()->adapted(), 0u);
  EXPECT_EQ(Served(*a.server), first_version);
  a.server->Shutdown();
  fs::remove_all(a.dir);
}

TEST(AdaptOnlineTest, NeedsTheStore) {
  service::ServerOptions options = InProcessOptions();
  options.adapt_online = true;
  service::Server server(options);
  const absl::StatusOr<service::Server::Ports> ports = server.Start();
  EXPECT_EQ(ports.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(ports.status().message().find("--adapt-online"), std::string::npos);
}

}  // namespace
}  // namespace wentwrong::testing
