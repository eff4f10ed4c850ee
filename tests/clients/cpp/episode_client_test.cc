// StreamEpisode against a real server in this process (service/server.h)
// on the shared test model set.
#include "clients/cpp/episode_client.h"

#include <cmath>
#include <limits>
#include <thread>

#include "clients/cpp/episode_requests.h"
#include "gmock/gmock.h"
#include "google/protobuf/util/message_differencer.h"
#include "gtest/gtest.h"
#include "service/server.h"
#include "service/session.h"
#include "tests/service/test_models.h"

namespace wentwrong::client {
namespace {

using ::testing::HasSubstr;

class EpisodeClientTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    service::ServerOptions options;
    options.grpc_address = "";  // in-process only
    options.http_address = "";
    options.models = wentwrong::testing::TestModelRoot();
    server_ = new service::Server(options);
    absl::StatusOr<service::Server::Ports> ports = server_->Start();
    ASSERT_TRUE(ports.ok()) << ports.status();
  }
  static void TearDownTestSuite() {
    delete server_;
    server_ = nullptr;
  }
  void SetUp() override {
    ASSERT_NE(server_, nullptr);
    stub_ = v1::AnomalyService::NewStub(server_->InProcessChannel());
  }
  static const Episode& SampleEpisode(size_t i) {
    return wentwrong::testing::SampleEpisodes().episodes.at(i);
  }

  static service::Server* server_;
  std::unique_ptr<v1::AnomalyService::Stub> stub_;
};
service::Server* EpisodeClientTest::server_ = nullptr;

TEST_F(EpisodeClientTest, AnswersEveryStepAndIdentifiesAtEnd) {
  const Episode& episode = SampleEpisode(1);
  const std::vector<v1::EpisodeRequest> requests = EpisodeRequests(episode);
  absl::StatusOr<EpisodeAnswers> answers = StreamEpisode(*stub_, requests);
  ASSERT_TRUE(answers.ok()) << answers.status();
  EXPECT_TRUE(answers->status.ok()) << answers->status.error_message();
  ASSERT_TRUE(answers->has_session);
  EXPECT_EQ(answers->session.episode_id(), episode.info.id());
  EXPECT_EQ(answers->session.engines_size(), 4);
  EXPECT_EQ(answers->steps_answered, episode.steps.size());
  ASSERT_EQ(answers->steps.size(), episode.steps.size());
  for (size_t i = 0; i < answers->steps.size(); ++i) {
    EXPECT_EQ(answers->steps[i].step(), i);
    EXPECT_EQ(answers->steps[i].engines_size(), 4);
  }
  EXPECT_TRUE(answers->errors.empty());
  EXPECT_EQ(answers->requests_written, requests.size());
  EXPECT_EQ(answers->last_answered_seq, requests.back().seq());
  const v1::Identification* final_id = answers->final_identification();
  ASSERT_NE(final_id, nullptr);
  EXPECT_EQ(final_id->steps(), episode.steps.size());
  EXPECT_EQ(final_id->verdicts_size(), 4);
}

TEST_F(EpisodeClientTest, SameIdentificationAsTheWholeEpisodeCall) {
  const Episode& episode = SampleEpisode(3);
  v1::IdentifyRequest request;
  request.mutable_start()->set_episode_id(episode.info.id());
  for (const v1::EpisodeStep& s : episode.steps) {
    *request.add_observations() = s.observation();
  }
  absl::StatusOr<v1::IdentifyResponse> whole = service::RunIdentify(
      request, wentwrong::testing::TestModels(), service::SessionOptions{});
  ASSERT_TRUE(whole.ok()) << whole.status();

  StreamOptions options;
  options.keep_steps = false;
  absl::StatusOr<EpisodeAnswers> answers =
      StreamEpisode(*stub_, EpisodeRequests(episode), options);
  ASSERT_TRUE(answers.ok()) << answers.status();
  EXPECT_TRUE(answers->steps.empty());
  EXPECT_EQ(answers->steps_answered, episode.steps.size());
  ASSERT_EQ(answers->identifications.size(),
            static_cast<size_t>(whole->identifications_size()));
  for (size_t i = 0; i < answers->identifications.size(); ++i) {
    EXPECT_TRUE(google::protobuf::util::MessageDifferencer::Equals(
        answers->identifications[i], whole->identifications(i)))
        << answers->identifications[i].DebugString() << "\nvs\n"
        << whole->identifications(i).DebugString();
  }
}

TEST_F(EpisodeClientTest, RefusedRequestsAreCollectedWithTheirSeq) {
  std::vector<v1::EpisodeRequest> requests = EpisodeRequests(SampleEpisode(0));
  v1::EpisodeRequest& bad = requests.at(5);
  bad.mutable_observation()->mutable_manipulation()->set_laser_distance_m(
      std::numeric_limits<double>::quiet_NaN());
  absl::StatusOr<EpisodeAnswers> answers = StreamEpisode(*stub_, requests);
  ASSERT_TRUE(answers.ok()) << answers.status();
  EXPECT_TRUE(answers->status.ok());
  ASSERT_EQ(answers->errors.size(), 1u);
  EXPECT_EQ(answers->errors[0].seq(), bad.seq());
  EXPECT_EQ(answers->errors[0].error().code(), 3);  // INVALID_ARGUMENT
  EXPECT_THAT(answers->errors[0].error().field(), HasSubstr("laser"));
  EXPECT_EQ(answers->steps_answered, requests.size() - 3);
  EXPECT_NE(answers->final_identification(), nullptr);
}

TEST_F(EpisodeClientTest, AStreamTheServerEndsKeepsItsStatus) {
  std::vector<v1::EpisodeRequest> requests = EpisodeRequests(SampleEpisode(0));
  requests[0].mutable_start()->add_engines("no-such-engine");
  absl::StatusOr<EpisodeAnswers> answers = StreamEpisode(*stub_, requests);
  ASSERT_TRUE(answers.ok()) << answers.status();
  EXPECT_FALSE(answers->status.ok());
  EXPECT_THAT(answers->status.error_message(), HasSubstr("no-such-engine"));
  EXPECT_EQ(answers->final_identification(), nullptr);
  EXPECT_FALSE(ToAbslStatus(answers->status).ok());
}

TEST_F(EpisodeClientTest, RealtimePacingGivesTheSameAnswers) {
  Episode episode = SampleEpisode(0);
  episode.steps.resize(20);  // 2 s of recording at 10 Hz
  episode.info.set_steps(20);
  StreamOptions options;
  options.realtime = true;
  options.speed = 40;  // 50 ms
  absl::StatusOr<EpisodeAnswers> paced =
      StreamEpisode(*stub_, EpisodeRequests(episode), options);
  ASSERT_TRUE(paced.ok()) << paced.status();
  EXPECT_TRUE(paced->status.ok());
  EXPECT_EQ(paced->steps_answered, 20u);
  ASSERT_NE(paced->final_identification(), nullptr);
  EXPECT_EQ(paced->final_identification()->steps(), 20u);
}

TEST_F(EpisodeClientTest, DeadlineEndsASlowStream) {
  StreamOptions options;
  options.realtime = true;  // the episode lasts about 20 s
  options.deadline_seconds = 0.2;
  absl::StatusOr<EpisodeAnswers> answers =
      StreamEpisode(*stub_, EpisodeRequests(SampleEpisode(0)), options);
  ASSERT_TRUE(answers.ok()) << answers.status();
  EXPECT_EQ(answers->status.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED);
  EXPECT_LT(answers->steps_answered, SampleEpisode(0).steps.size());
  EXPECT_EQ(answers->final_identification(), nullptr);
}

TEST_F(EpisodeClientTest, ConcurrentStreamsOnOneStub) {
  std::vector<absl::StatusOr<EpisodeAnswers>> answers(4);
  std::vector<std::thread> threads;
  for (size_t i = 0; i < answers.size(); ++i) {
    threads.emplace_back([&, i] {
      answers[i] = StreamEpisode(*stub_, EpisodeRequests(SampleEpisode(i)));
    });
  }
  for (std::thread& t : threads) t.join();
  for (size_t i = 0; i < answers.size(); ++i) {
    ASSERT_TRUE(answers[i].ok()) << answers[i].status();
    EXPECT_TRUE(answers[i]->status.ok());
    EXPECT_EQ(answers[i]->session.episode_id(), SampleEpisode(i).info.id());
    EXPECT_EQ(answers[i]->steps_answered, SampleEpisode(i).steps.size());
  }
}

TEST_F(EpisodeClientTest, BadArgumentsAreRefusedBeforeCalling) {
  EXPECT_EQ(StreamEpisode(*stub_, {}).status().code(),
            absl::StatusCode::kInvalidArgument);
  std::vector<v1::EpisodeRequest> no_start = EpisodeRequests(SampleEpisode(0));
  no_start.erase(no_start.begin());
  EXPECT_THAT(StreamEpisode(*stub_, no_start).status().message(),
              HasSubstr("not Start"));
  StreamOptions slow;
  slow.speed = 0;
  EXPECT_THAT(StreamEpisode(*stub_, EpisodeRequests(SampleEpisode(0)), slow)
                  .status()
                  .message(),
              HasSubstr("speed"));
}

}  // namespace
}  // namespace wentwrong::client
