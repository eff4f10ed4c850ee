// Per-token limits with a tokens file, through the server over TCP: a
// token's own max_streams, max_messages_per_second and max_message_bytes
// win over the per-token flags, and each token is counted apart from the
// others on the same connection.
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <memory>
#include <string>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "service/server.h"
#include "tests/service/server_test_util.h"
#include "tests/service/test_models.h"

namespace wentwrong::testing {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;
using v1::EpisodeRequest;
using v1::EpisodeResponse;

using Stream = grpc::ClientReaderWriter<EpisodeRequest, EpisodeResponse>;

constexpr char kTokens[] =
    "# name   token                      scopes  limits\n"
    "own      own-secret-0123456789      stream  max_streams=2\n"
    "plain    plain-secret-0123456789    stream\n"
    "slow     slow-secret-0123456789     stream  max_messages_per_second=0.01\n"
    "small    small-secret-0123456789    stream  max_message_bytes=64\n";

class LimitsTokensTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("wentwrong_limits_tokens_" + std::to_string(getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    std::ofstream(dir_ / "tokens") << kTokens;
    service::ServerOptions options = InProcessOptions();
    options.tokens_file = dir_ / "tokens";
    options.limits.max_streams_per_token = 1;
    options.limits.message_burst_seconds = 300;  // 0.01/s: 3 messages
    tcp_ = StartTcpServer(options);
    ASSERT_NE(tcp_.server, nullptr);
    stub_ = v1::AnomalyService::NewStub(tcp_.channel);
    requests_ = EpisodeStream(SampleEpisodes().episodes.at(0));
  }
  void TearDown() override {
    tcp_.server.reset();
    fs::remove_all(dir_);
  }

  struct Call {
    std::unique_ptr<grpc::ClientContext> context;
    std::unique_ptr<Stream> stream;
  };
  Call Begin(const std::string& token) {
    Call call;
    call.context = std::make_unique<grpc::ClientContext>();
    call.context->AddMetadata("authorization", "Bearer " + token);
    call.stream = stub_->StreamEpisode(call.context.get());
    return call;
  }
  // A stream of `token` that has its SessionInfo.
  Call Open(const std::string& token) {
    Call call = Begin(token);
    EpisodeResponse response;
    EXPECT_TRUE(call.stream->Write(requests_.front()));
    EXPECT_TRUE(call.stream->Read(&response));
    EXPECT_EQ(response.kind_case(), EpisodeResponse::kSession);
    return call;
  }
  // Writes `requests` until the stream breaks, then returns its status.
  static grpc::Status Send(Call& call,
                           const std::vector<EpisodeRequest>& requests) {
    for (const EpisodeRequest& request : requests) {
      if (!call.stream->Write(request)) break;
    }
    call.stream->WritesDone();
    EpisodeResponse response;
    while (call.stream->Read(&response)) {
    }
    return call.stream->Finish();
  }

  fs::path dir_;
  TcpServer tcp_;
  std::unique_ptr<v1::AnomalyService::Stub> stub_;
  std::vector<EpisodeRequest> requests_;
};

TEST_F(LimitsTokensTest, ATokensOwnStreamLimitWinsOverTheFlag) {
  Call own1 = Open("own-secret-0123456789");
  Call own2 = Open("own-secret-0123456789");
  Call plain = Open("plain-secret-0123456789");
  Call own3 = Begin("own-secret-0123456789");
  grpc::Status refused = Send(own3, {requests_.front()});
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_EQ(refused.error_message(),
            "limit --max-streams-per-token (2: the token's max_streams in the "
            "tokens file) reached for token 'own'");
  Call plain2 = Begin("plain-secret-0123456789");
  refused = Send(plain2, {requests_.front()});
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_EQ(refused.error_message(),
            "limit --max-streams-per-token (1) reached for token 'plain'");
  const std::vector<EpisodeRequest> rest(requests_.begin() + 1,
                                         requests_.end());
  for (Call* call : {&own1, &own2, &plain}) {
    const grpc::Status status = Send(*call, rest);
    EXPECT_TRUE(status.ok()) << status.error_message();
  }
}

TEST_F(LimitsTokensTest, ATokensOwnRateEndsItsStreamAndNotTheOthers) {
  Call slow = Open("slow-secret-0123456789");  // 1 of its 3 messages
  Call plain = Open("plain-secret-0123456789");
  const std::vector<EpisodeRequest> rest(requests_.begin() + 1,
                                         requests_.end());
  const grpc::Status limited = Send(slow, rest);
  EXPECT_EQ(limited.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_EQ(limited.error_message(),
            "limit --max-messages-per-second-per-token (0.01: the token's "
            "max_messages_per_second in the tokens file, bursts of 3) "
            "reached for token 'slow'");
  const grpc::Status status = Send(plain, rest);
  EXPECT_TRUE(status.ok()) << status.error_message();
}

TEST_F(LimitsTokensTest, ATokensOwnBytesPerMessageEndsAStreamNamingTheSize) {
  Call small = Open("small-secret-0123456789");
  ASSERT_GT(requests_.at(1).ByteSizeLong(), 64u);
  const grpc::Status limited = Send(small, {requests_.at(1)});
  EXPECT_EQ(limited.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_EQ(limited.error_message(),
            "limit --max-message-bytes (64: the token's max_message_bytes in "
            "the tokens file) exceeded by a message of " +
                std::to_string(requests_.at(1).ByteSizeLong()) +
                " bytes for token 'small'");
  // Identify with the token: the whole episode is one message, refused.
  grpc::ClientContext context;
  context.AddMetadata("authorization", "Bearer small-secret-0123456789");
  v1::IdentifyResponse response;
  const grpc::Status identify = stub_->Identify(
      &context, EpisodeIdentifyRequest(SampleEpisodes().episodes.at(0)),
      &response);
  EXPECT_EQ(identify.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_THAT(identify.error_message(),
              HasSubstr("limit --max-message-bytes (64"));
  EXPECT_THAT(tcp_.server->metrics().Serialize(),
              HasSubstr("wentwrong_limit_refusals_total{limit=\"message_bytes_"
                        "per_token\"} 2"));
}

}  // namespace
}  // namespace wentwrong::testing
