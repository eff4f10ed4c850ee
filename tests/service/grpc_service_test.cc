// The StreamEpisode protocol, Identify and ListModels through an
// in-process channel to a Server on the test models.
#include <memory>
#include <vector>

#include "google/protobuf/util/message_differencer.h"
#include "gtest/gtest.h"
#include "service/server.h"
#include "tests/service/server_test_util.h"
#include "tests/service/test_models.h"

namespace wentwrong::testing {
namespace {

using google::protobuf::util::MessageDifferencer;
using v1::EpisodeResponse;

class GrpcServiceTest : public ::testing::Test {
 protected:
  void SetUp() override {
    server_ = StartServer(InProcessOptions());
    ASSERT_NE(server_, nullptr);
    stub_ = v1::AnomalyService::NewStub(server_->InProcessChannel());
  }

  std::unique_ptr<service::Server> server_;
  std::unique_ptr<v1::AnomalyService::Stub> stub_;
};

TEST_F(GrpcServiceTest, StreamAnswersEveryRequestInOrder) {
  const Episode& episode = SampleEpisodes().episodes.at(0);
  const std::vector<v1::EpisodeRequest> requests = EpisodeStream(episode);
  StreamResult result = RunStream(*stub_, requests);
  ASSERT_TRUE(result.status.ok()) << result.status.error_message();
  ASSERT_GE(result.responses.size(), requests.size());

  // SessionInfo answers Start.
  const EpisodeResponse& info = result.responses.front();
  ASSERT_EQ(info.kind_case(), EpisodeResponse::kSession);
  EXPECT_EQ(info.seq(), 1u);
  EXPECT_EQ(info.session().episode_id(), episode.info.id());
  EXPECT_EQ(info.session().model_set(), "default");
  EXPECT_FALSE(info.session().engines().empty());

  // One StepResult per observation, in order, seq echoed; an
  // identification with trigger DETECTION right after the first detected
  // step, if any; the END identification last, answering End's seq.
  uint32_t step = 0;
  bool detected = false;
  size_t i = 1;
  for (; i + 1 < result.responses.size(); ++i) {
    const EpisodeResponse& response = result.responses[i];
    if (response.kind_case() == EpisodeResponse::kIdentification) {
      EXPECT_EQ(response.identification().trigger(),
                v1::Identification::TRIGGER_DETECTION);
      ASSERT_EQ(result.responses[i - 1].kind_case(), EpisodeResponse::kStep);
      EXPECT_TRUE(result.responses[i - 1].step().detected());
      EXPECT_EQ(response.seq(), result.responses[i - 1].seq());
      continue;
    }
    ASSERT_EQ(response.kind_case(), EpisodeResponse::kStep) << "answer " << i;
    EXPECT_EQ(response.seq(), step + 2);
    EXPECT_EQ(response.step().step(), step);
    EXPECT_DOUBLE_EQ(response.step().t(),
                     episode.steps[step].observation().t());
    EXPECT_EQ(response.step().engines_size(), info.session().engines_size());
    for (const v1::EngineStep& engine : response.step().engines()) {
      EXPECT_EQ(engine.probabilities_size(), info.session().classes_size());
    }
    if (response.step().detected() && !detected) {
      detected = true;
      if (i + 1 < result.responses.size()) {
        EXPECT_EQ(result.responses[i + 1].kind_case(),
                  EpisodeResponse::kIdentification);
      }
    }
    ++step;
  }
  EXPECT_EQ(step, episode.steps.size());
  const EpisodeResponse& last = result.responses.back();
  ASSERT_EQ(last.kind_case(), EpisodeResponse::kIdentification);
  EXPECT_EQ(last.seq(), requests.back().seq());
  EXPECT_EQ(last.identification().trigger(), v1::Identification::TRIGGER_END);
  EXPECT_EQ(last.identification().steps(), episode.steps.size());
  EXPECT_EQ(last.identification().verdicts_size(),
            info.session().engines_size());
}

TEST_F(GrpcServiceTest, IdentifyEqualsTheStream) {
  for (const Episode& episode : SampleEpisodes().episodes) {
    StreamResult stream = RunStream(*stub_, EpisodeStream(episode));
    ASSERT_TRUE(stream.status.ok()) << stream.status.error_message();

    v1::IdentifyRequest request = EpisodeIdentifyRequest(episode);
    request.set_include_steps(true);
    grpc::ClientContext context;
    v1::IdentifyResponse response;
    grpc::Status status = stub_->Identify(&context, request, &response);
    ASSERT_TRUE(status.ok()) << status.error_message();

    EXPECT_TRUE(MessageDifferencer::Equals(response.session(),
                                           stream.responses.front().session()));
    std::vector<EpisodeResponse> steps =
        OfKind(stream.responses, EpisodeResponse::kStep);
    ASSERT_EQ(response.steps_size(), static_cast<int>(steps.size()));
    for (size_t i = 0; i < steps.size(); ++i) {
      EXPECT_TRUE(
          MessageDifferencer::Equals(response.steps(i), steps[i].step()))
          << episode.info.id() << " step " << i;
    }
    std::vector<EpisodeResponse> identifications =
        OfKind(stream.responses, EpisodeResponse::kIdentification);
    ASSERT_EQ(response.identifications_size(),
              static_cast<int>(identifications.size()));
    for (size_t i = 0; i < identifications.size(); ++i) {
      EXPECT_TRUE(MessageDifferencer::Equals(
          response.identifications(i), identifications[i].identification()))
          << episode.info.id();
    }
    EXPECT_EQ(response.errors_size(), 0);
  }
}

TEST_F(GrpcServiceTest, HalfCloseWithoutEndIsAnsweredAsEnd) {
  const Episode& episode = SampleEpisodes().episodes.at(1);
  std::vector<v1::EpisodeRequest> requests = EpisodeStream(episode);
  const uint64_t end_seq = requests.back().seq();
  requests.pop_back();  // no End
  StreamResult result = RunStream(*stub_, requests);
  ASSERT_TRUE(result.status.ok()) << result.status.error_message();
  const EpisodeResponse& last = result.responses.back();
  ASSERT_EQ(last.kind_case(), EpisodeResponse::kIdentification);
  EXPECT_EQ(last.identification().trigger(), v1::Identification::TRIGGER_END);
  EXPECT_EQ(last.seq(), end_seq);
  EXPECT_EQ(last.identification().steps(), episode.steps.size());
}

TEST_F(GrpcServiceTest, ListModelsNamesTheDefaultSet) {
  grpc::ClientContext context;
  v1::ListModelsResponse response;
  grpc::Status status =
      stub_->ListModels(&context, v1::ListModelsRequest(), &response);
  ASSERT_TRUE(status.ok()) << status.error_message();
  ASSERT_EQ(response.model_sets_size(), 1);
  const v1::ModelSetSummary& set = response.model_sets(0);
  EXPECT_EQ(set.name(), "default");
  EXPECT_TRUE(set.is_default());
  EXPECT_EQ(set.version(), TestModels()->summary.version());
  EXPECT_EQ(set.engines_size(), TestModels()->summary.engines_size());
}

}  // namespace
}  // namespace wentwrong::testing
