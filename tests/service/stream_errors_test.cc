// Every way a stream can go wrong: protocol violations end it with a code,
// bad requests get an in-stream RequestError and the session goes on.
#include <chrono>
#include <cmath>
#include <limits>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "service/server.h"
#include "tests/service/server_test_util.h"
#include "tests/service/test_models.h"

namespace wentwrong::testing {
namespace {

using ::testing::HasSubstr;
using v1::EpisodeRequest;
using v1::EpisodeResponse;

class StreamErrorsTest : public ::testing::Test {
 protected:
  void Start(const service::ServerOptions& options) {
    server_ = StartServer(options);
    ASSERT_NE(server_, nullptr);
    stub_ = v1::AnomalyService::NewStub(server_->InProcessChannel());
  }
  void SetUp() override { Start(InProcessOptions()); }

  // The first `n` observations of sample episode 0 after a Start.
  static std::vector<EpisodeRequest> Prefix(size_t n) {
    std::vector<EpisodeRequest> all =
        EpisodeStream(SampleEpisodes().episodes.at(0));
    std::vector<EpisodeRequest> out(all.begin(), all.begin() + 1 + n);
    return out;
  }
  static EpisodeRequest End(uint64_t seq) {
    EpisodeRequest end;
    end.set_seq(seq);
    end.mutable_end();
    return end;
  }
  // The RequestErrors of a result.
  static std::vector<EpisodeResponse> Errors(const StreamResult& result) {
    return OfKind(result.responses, EpisodeResponse::kError);
  }

  std::unique_ptr<service::Server> server_;
  std::unique_ptr<v1::AnomalyService::Stub> stub_;
};

TEST_F(StreamErrorsTest, ObservationBeforeStartEndsTheStream) {
  std::vector<EpisodeRequest> requests = Prefix(2);
  requests.erase(requests.begin());  // no Start: seq 2 comes first
  StreamResult result = RunStream(*stub_, requests);
  EXPECT_EQ(result.status.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_EQ(result.status.error_message(),
            "seq 2: the first request must be Start, got observation");
  EXPECT_TRUE(result.responses.empty());
}

TEST_F(StreamErrorsTest, SecondStartIsRefusedInTheStream) {
  std::vector<EpisodeRequest> requests = Prefix(3);
  EpisodeRequest again = requests.front();
  again.set_seq(5);
  requests.push_back(again);
  requests.push_back(End(6));
  StreamResult result = RunStream(*stub_, requests);
  ASSERT_TRUE(result.status.ok()) << result.status.error_message();
  std::vector<EpisodeResponse> errors = Errors(result);
  ASSERT_EQ(errors.size(), 1u);
  EXPECT_EQ(errors[0].seq(), 5u);
  EXPECT_NE(errors[0].error().code(), 0);
  EXPECT_EQ(OfKind(result.responses, EpisodeResponse::kStep).size(), 3u);
  EXPECT_EQ(result.responses.back().kind_case(),
            EpisodeResponse::kIdentification);
}

TEST_F(StreamErrorsTest, UnknownEngineIsNotFound) {
  std::vector<EpisodeRequest> requests = Prefix(1);
  requests.front().mutable_start()->add_engines("no-such-engine");
  StreamResult result = RunStream(*stub_, requests);
  EXPECT_EQ(result.status.error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_THAT(result.status.error_message(), HasSubstr("no-such-engine"));
}

TEST_F(StreamErrorsTest, UnknownModelSetIsNotFound) {
  std::vector<EpisodeRequest> requests = Prefix(1);
  requests.front().mutable_start()->set_model_set("no-such-set");
  StreamResult result = RunStream(*stub_, requests);
  EXPECT_EQ(result.status.error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_THAT(result.status.error_message(), HasSubstr("no-such-set"));
}

TEST_F(StreamErrorsTest, NanValueIsRefusedAndTheSessionGoesOn) {
  std::vector<EpisodeRequest> requests = Prefix(4);
  requests[2].mutable_observation()->mutable_manipulation()->set_gripper_force(
      std::numeric_limits<double>::quiet_NaN());
  requests.push_back(End(6));
  StreamResult result = RunStream(*stub_, requests);
  ASSERT_TRUE(result.status.ok()) << result.status.error_message();
  std::vector<EpisodeResponse> errors = Errors(result);
  ASSERT_EQ(errors.size(), 1u);
  EXPECT_EQ(errors[0].seq(), 3u);
  EXPECT_EQ(errors[0].error().code(),
            static_cast<int>(grpc::StatusCode::INVALID_ARGUMENT));
  EXPECT_THAT(errors[0].error().field(), HasSubstr("gripper_force"));
  // The refused observation is not in the history.
  EXPECT_EQ(result.responses.back().identification().steps(), 3u);
}

TEST_F(StreamErrorsTest, TimeGoingBackOrRepeatedIsRefused) {
  std::vector<EpisodeRequest> requests = Prefix(3);
  EpisodeRequest repeated = requests[3];  // t of the third observation
  repeated.set_seq(5);
  EpisodeRequest back = requests[1];  // t of the first
  back.set_seq(6);
  requests.push_back(repeated);
  requests.push_back(back);
  requests.push_back(End(7));
  StreamResult result = RunStream(*stub_, requests);
  ASSERT_TRUE(result.status.ok()) << result.status.error_message();
  std::vector<EpisodeResponse> errors = Errors(result);
  ASSERT_EQ(errors.size(), 2u);
  EXPECT_EQ(errors[0].seq(), 5u);
  EXPECT_EQ(errors[1].seq(), 6u);
  for (const EpisodeResponse& error : errors) {
    EXPECT_EQ(error.error().code(),
              static_cast<int>(grpc::StatusCode::INVALID_ARGUMENT));
  }
  EXPECT_EQ(result.responses.back().identification().steps(), 3u);
}

TEST_F(StreamErrorsTest, OversizeMessageIsResourceExhausted) {
  service::ServerOptions options = InProcessOptions();
  options.max_message_bytes = 1024;
  Start(options);
  std::vector<EpisodeRequest> requests = Prefix(1);
  requests.front().mutable_start()->set_episode_id(std::string(2000, 'x'));
  StreamResult result = RunStream(*stub_, requests);
  EXPECT_EQ(result.status.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
}

TEST_F(StreamErrorsTest, TooManyStepsAreRefusedAndEndStillIdentifies) {
  service::ServerOptions options = InProcessOptions();
  options.session.max_steps = 5;
  Start(options);
  std::vector<EpisodeRequest> requests = Prefix(7);
  requests.push_back(End(9));
  StreamResult result = RunStream(*stub_, requests);
  ASSERT_TRUE(result.status.ok()) << result.status.error_message();
  EXPECT_EQ(result.responses.front().session().max_steps(), 5u);
  std::vector<EpisodeResponse> errors = Errors(result);
  ASSERT_EQ(errors.size(), 2u);
  EXPECT_EQ(errors[0].seq(), 7u);
  EXPECT_EQ(errors[0].error().code(),
            static_cast<int>(grpc::StatusCode::RESOURCE_EXHAUSTED));
  EXPECT_EQ(result.responses.back().identification().steps(), 5u);
}

// Opens a stream, sends Start and waits for SessionInfo.
struct OpenStream {
  grpc::ClientContext context;
  std::unique_ptr<grpc::ClientReaderWriter<EpisodeRequest, EpisodeResponse>>
      stream;
  EpisodeResponse first;
  bool answered = false;

  OpenStream(v1::AnomalyService::Stub& stub, const EpisodeRequest& start) {
    stream = stub.StreamEpisode(&context);
    answered = stream->Write(start) && stream->Read(&first);
  }
};

TEST_F(StreamErrorsTest, TooManySessionsIsResourceExhausted) {
  service::ServerOptions options = InProcessOptions();
  options.max_sessions = 2;
  Start(options);
  const EpisodeRequest start = Prefix(0).front();
  OpenStream a(*stub_, start);
  OpenStream b(*stub_, start);
  ASSERT_TRUE(a.answered && b.answered);
  OpenStream c(*stub_, start);
  EXPECT_FALSE(c.answered);
  grpc::Status refused = c.stream->Finish();
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_THAT(refused.error_message(), HasSubstr("--max-sessions 2"));
  for (OpenStream* open : {&a, &b}) {
    ASSERT_TRUE(open->stream->Write(End(2)));
    open->stream->WritesDone();
    EpisodeResponse response;
    while (open->stream->Read(&response)) {
    }
    EXPECT_TRUE(open->stream->Finish().ok());
  }
  // The slots are free again once the server has finished with both
  // streams (it releases them after the client has seen their status).
  for (int i = 0; i < 500 && server_->core().open_sessions() > 0; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  OpenStream d(*stub_, start);
  EXPECT_TRUE(d.answered);
  d.stream->WritesDone();
  EpisodeResponse response;
  while (d.stream->Read(&response)) {
  }
  EXPECT_TRUE(d.stream->Finish().ok());
}

TEST_F(StreamErrorsTest, IdleStreamEndsWithDeadlineExceeded) {
  service::ServerOptions options = InProcessOptions();
  options.idle_timeout_s = 1;
  Start(options);
  OpenStream open(*stub_, Prefix(0).front());
  ASSERT_TRUE(open.answered);
  EpisodeResponse response;
  EXPECT_FALSE(open.stream->Read(&response));  // returns when reaped
  grpc::Status status = open.stream->Finish();
  EXPECT_EQ(status.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED);
  EXPECT_EQ(status.error_message(), "idle for 1 s (--idle-timeout)");
  // The reactor is gone once gRPC is done with it.
  for (int i = 0; i < 500 && server_->open_streams() > 0; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  EXPECT_EQ(server_->open_streams(), 0u);
}

}  // namespace
}  // namespace wentwrong::testing
