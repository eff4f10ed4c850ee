// Start.options.resume: a client that resends a broken stream from Start
// gets SessionInfo and then exactly the answers it had not received, the
// tail of an uninterrupted run, on the version it began on even after a
// reload; a model version the server does not have is refused.
#include <chrono>
#include <cstdint>
#include <limits>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "engine/model/model_set.h"
#include "gmock/gmock.h"
#include "google/protobuf/util/message_differencer.h"
#include "gtest/gtest.h"
#include "service/server.h"
#include "tests/engine/data/test_episodes.h"
#include "tests/service/server_test_util.h"
#include "tests/service/test_models.h"

namespace wentwrong::testing {
namespace {

using ::google::protobuf::util::MessageDifferencer;
using ::testing::HasSubstr;
using v1::EpisodeRequest;
using v1::EpisodeResponse;

class ResumeTest : public ::testing::Test {
 protected:
  void SetUp() override {
    server_ = StartServer(InProcessOptions());
    ASSERT_NE(server_, nullptr);
    stub_ = v1::AnomalyService::NewStub(server_->InProcessChannel());
  }

  // The requests of the first sample episode whose detector fires (so
  // that a step is followed by a detection Identification), with a refused
  // observation (NaN) in the middle, so that every kind of answer is
  // counted.
  std::vector<EpisodeRequest> Requests() {
    for (const Episode& episode : SampleEpisodes().episodes) {
      std::vector<EpisodeRequest> requests = EpisodeStream(episode);
      EpisodeRequest bad = requests[3];
      bad.mutable_observation()->mutable_manipulation()->set_gripper_force(
          std::numeric_limits<double>::quiet_NaN());
      requests.insert(requests.begin() + 3, bad);
      for (size_t i = 0; i < requests.size(); ++i) requests[i].set_seq(i + 1);
      const StreamResult run = RunStream(*stub_, requests);
      if (OfKind(run.responses, EpisodeResponse::kIdentification).size() == 2) {
        return requests;
      }
    }
    ADD_FAILURE() << "no sample episode detects";
    return {};
  }

  static std::vector<EpisodeRequest> Resumed(
      std::vector<EpisodeRequest> requests, uint64_t answers_received,
      const std::string& model_version) {
    v1::Resume* resume =
        requests.front().mutable_start()->mutable_options()->mutable_resume();
    resume->set_answers_received(answers_received);
    resume->set_model_version(model_version);
    return requests;
  }

  std::unique_ptr<service::Server> server_;
  std::unique_ptr<v1::AnomalyService::Stub> stub_;
};

TEST_F(ResumeTest, ResumedStreamGetsExactlyTheTailOfAnUninterruptedRun) {
  const std::vector<EpisodeRequest> requests = Requests();
  const StreamResult whole = RunStream(*stub_, requests);
  ASSERT_TRUE(whole.status.ok()) << whole.status.error_message();
  ASSERT_GE(whole.responses.size(), 4u);
  ASSERT_EQ(whole.responses[0].kind_case(), EpisodeResponse::kSession);
  ASSERT_EQ(OfKind(whole.responses, EpisodeResponse::kIdentification).size(),
            2u)
      << "the episode should detect and then end";
  ASSERT_EQ(OfKind(whole.responses, EpisodeResponse::kError).size(), 1u);
  const std::string version = whole.responses[0].session().model_version();
  const std::vector<EpisodeResponse> answers(whole.responses.begin() + 1,
                                             whole.responses.end());
  // The detection Identification's index: resuming right before and right
  // after it splits one request's answers.
  size_t detection = 0;
  for (size_t i = 0; i < answers.size(); ++i) {
    if (answers[i].has_identification()) {
      detection = i;
      break;
    }
  }
  for (const uint64_t n :
       std::vector<uint64_t>{0, 1, 2, 3, detection, detection + 1,
                             answers.size() - 1, answers.size()}) {
    SCOPED_TRACE(n);
    const StreamResult resumed =
        RunStream(*stub_, Resumed(requests, n, version));
    ASSERT_TRUE(resumed.status.ok()) << resumed.status.error_message();
    ASSERT_EQ(resumed.responses.size(), 1 + answers.size() - n);
    EXPECT_TRUE(
        MessageDifferencer::Equals(resumed.responses[0], whole.responses[0]));
    for (size_t i = n; i < answers.size(); ++i) {
      EXPECT_TRUE(
          MessageDifferencer::Equals(resumed.responses[1 + i - n], answers[i]))
          << "answer " << i << ": "
          << resumed.responses[1 + i - n].DebugString() << " instead of "
          << answers[i].DebugString();
    }
  }
}

TEST_F(ResumeTest, AStreamBegunBeforeAReloadResumesOnItsVersion) {
  // A server of its own, on a copy of the models it can add a version to.
  const std::filesystem::path root = FreshDir();
  std::filesystem::copy(TestModelRoot(), root,
                        std::filesystem::copy_options::recursive);
  service::ServerOptions options = InProcessOptions();
  options.models = root;
  server_ = StartServer(options);
  ASSERT_NE(server_, nullptr);
  stub_ = v1::AnomalyService::NewStub(server_->InProcessChannel());
  const std::vector<EpisodeRequest> requests = Requests();
  const StreamResult whole = RunStream(*stub_, requests);
  ASSERT_TRUE(whole.status.ok()) << whole.status.error_message();
  const std::string began_on = whole.responses[0].session().model_version();

  absl::StatusOr<model::VersionWriter> writer =
      model::VersionWriter::Begin(root, "default");
  ASSERT_TRUE(writer.ok()) << writer.status();
  for (const v1::ModelBundle& bundle : TestModels()->set.bundles) {
    ASSERT_TRUE(writer->Add(bundle).ok());
  }
  ASSERT_TRUE(writer->Commit().ok());
  ASSERT_TRUE(server_->Reload().ok());
  ASSERT_EQ((*server_->models().Find(""))->set.version, writer->version());

  const uint64_t n = 5;
  const StreamResult resumed =
      RunStream(*stub_, Resumed(requests, n, began_on));
  ASSERT_TRUE(resumed.status.ok()) << resumed.status.error_message();
  ASSERT_EQ(resumed.responses.size(), whole.responses.size() - n);
  EXPECT_EQ(resumed.responses[0].session().model_version(), began_on);
  for (size_t i = 1; i < resumed.responses.size(); ++i) {
    EXPECT_TRUE(MessageDifferencer::Equals(resumed.responses[i],
                                           whole.responses[i + n]))
        << "answer " << i;
  }
  // A new stream gets the new version.
  const StreamResult fresh = RunStream(*stub_, requests);
  ASSERT_TRUE(fresh.status.ok());
  EXPECT_EQ(fresh.responses[0].session().model_version(), writer->version());
}

TEST_F(ResumeTest, HalfCloseWithoutEndIsSuppressedLikeEnd) {
  std::vector<EpisodeRequest> requests = Requests();
  requests.pop_back();  // no End: closing the stream identifies
  const StreamResult whole = RunStream(*stub_, requests);
  ASSERT_TRUE(whole.status.ok()) << whole.status.error_message();
  const size_t answers = whole.responses.size() - 1;
  const StreamResult resumed =
      RunStream(*stub_, Resumed(requests, answers - 1,
                                whole.responses[0].session().model_version()));
  ASSERT_TRUE(resumed.status.ok()) << resumed.status.error_message();
  ASSERT_EQ(resumed.responses.size(), 2u);
  EXPECT_TRUE(
      MessageDifferencer::Equals(resumed.responses[1], whole.responses.back()));
}

TEST_F(ResumeTest, MoreAnswersThanTheSessionMakesLeaveOnlySessionInfo) {
  const std::vector<EpisodeRequest> requests = Requests();
  const StreamResult whole = RunStream(*stub_, requests);
  ASSERT_TRUE(whole.status.ok());
  const StreamResult resumed =
      RunStream(*stub_, Resumed(requests, whole.responses.size() + 100,
                                whole.responses[0].session().model_version()));
  ASSERT_TRUE(resumed.status.ok()) << resumed.status.error_message();
  ASSERT_EQ(resumed.responses.size(), 1u);
  EXPECT_EQ(resumed.responses[0].kind_case(), EpisodeResponse::kSession);
}

TEST_F(ResumeTest, AnotherModelVersionIsRefused) {
  const std::vector<EpisodeRequest> requests = Requests();
  const StreamResult whole = RunStream(*stub_, requests);
  ASSERT_TRUE(whole.status.ok());
  const std::string served = whole.responses[0].session().model_version();
  const StreamResult resumed =
      RunStream(*stub_, Resumed(requests, 3, "1999-01-01T00-00-00"));
  EXPECT_EQ(resumed.status.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_THAT(resumed.status.error_message(), HasSubstr("1999-01-01T00-00-00"));
  EXPECT_THAT(resumed.status.error_message(), HasSubstr(served));
  EXPECT_THAT(resumed.status.error_message(),
              HasSubstr("start.options.resume.model_version"));
  EXPECT_TRUE(resumed.responses.empty());
  // The refused session does not stay open: its slot is freed when gRPC is
  // done with the stream, which may be just after the client has its status.
  for (int i = 0; i < 500 && server_->core().open_sessions() > 0; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  EXPECT_EQ(server_->core().open_sessions(), 0u);
}

TEST_F(ResumeTest, ModelVersionIsRequired) {
  const StreamResult resumed = RunStream(*stub_, Resumed(Requests(), 3, ""));
  EXPECT_EQ(resumed.status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(resumed.status.error_message(),
              HasSubstr("start.options.resume.model_version"));
  EXPECT_TRUE(resumed.responses.empty());
}

TEST_F(ResumeTest, MetricsCountResumedStreamsAndSuppressedAnswers) {
  const std::vector<EpisodeRequest> requests = Requests();
  const StreamResult whole = RunStream(*stub_, requests);
  ASSERT_TRUE(whole.status.ok());
  const std::string version = whole.responses[0].session().model_version();
  ASSERT_TRUE(RunStream(*stub_, Resumed(requests, 5, version)).status.ok());
  ASSERT_TRUE(RunStream(*stub_, Resumed(requests, 2, version)).status.ok());
  const std::string metrics = server_->metrics().Serialize();
  EXPECT_THAT(metrics, HasSubstr("\nwentwrong_streams_resumed_total 2\n"));
  EXPECT_THAT(metrics,
              HasSubstr("\nwentwrong_resume_answers_suppressed_total 7\n"));
}

}  // namespace
}  // namespace wentwrong::testing
