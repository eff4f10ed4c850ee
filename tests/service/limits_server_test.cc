// The limits per connection and per token through the server, over TCP:
// one stream too many on a connection or with a token is refused naming
// the limit, a stream sending faster than its rate is ended with
// RESOURCE_EXHAUSTED naming it (its answers so far intact), Identify over
// gRPC and HTTP (429) is charged one message, and each refusal is counted
// in wentwrong_limit_refusals_total{limit}. Without a tokens file every
// caller is the token "anonymous".
#include <chrono>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "gmock/gmock.h"
#include "google/protobuf/util/json_util.h"
#include "gtest/gtest.h"
#include "service/server.h"
#include "tests/service/server_test_util.h"
#include "tests/service/test_models.h"

// Last: the <resolv.h> it includes defines _res, which Eigen uses.
#include <httplib.h>

namespace wentwrong::testing {
namespace {

using ::testing::HasSubstr;
using v1::EpisodeRequest;
using v1::EpisodeResponse;

using Stream = grpc::ClientReaderWriter<EpisodeRequest, EpisodeResponse>;

// A stream that has its SessionInfo: the server holds its lease.
struct OpenStream {
  std::unique_ptr<grpc::ClientContext> context;
  std::unique_ptr<Stream> stream;
};

OpenStream Open(v1::AnomalyService::Stub& stub, const EpisodeRequest& start) {
  OpenStream open;
  open.context = std::make_unique<grpc::ClientContext>();
  open.stream = stub.StreamEpisode(open.context.get());
  EpisodeResponse response;
  EXPECT_TRUE(open.stream->Write(start));
  EXPECT_TRUE(open.stream->Read(&response));
  EXPECT_EQ(response.kind_case(), EpisodeResponse::kSession);
  return open;
}

// The status of a stream refused before it began.
grpc::Status Refused(v1::AnomalyService::Stub& stub,
                     const EpisodeRequest& start) {
  grpc::ClientContext context;
  std::unique_ptr<Stream> stream = stub.StreamEpisode(&context);
  stream->Write(start);  // may fail: the server ends the stream at once
  EpisodeResponse response;
  EXPECT_FALSE(stream->Read(&response)) << "the refused stream answered";
  return stream->Finish();
}

// Ends an open stream with End and returns its status.
grpc::Status Close(OpenStream& open, uint64_t seq) {
  EpisodeRequest end;
  end.set_seq(seq);
  end.mutable_end();
  open.stream->Write(end);
  open.stream->WritesDone();
  EpisodeResponse response;
  while (open.stream->Read(&response)) {
  }
  return open.stream->Finish();
}

// Waits (up to 30 s) until the server counts `n` open streams.
bool WaitForOpenStreams(service::Server& server, size_t n) {
  for (int i = 0; i < 3000 && server.open_streams() != n; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return server.open_streams() == n;
}

std::string Metrics(service::Server& server) {
  return server.metrics().Serialize();
}

// A server on free loopback ports (gRPC, and HTTP when the options ask).
struct Served {
  std::unique_ptr<service::Server> server;
  service::Server::Ports ports;
};
Served Serve(service::ServerOptions options) {
  options.grpc_address = "127.0.0.1:0";
  Served served;
  served.server = std::make_unique<service::Server>(options);
  absl::StatusOr<service::Server::Ports> ports = served.server->Start();
  EXPECT_TRUE(ports.ok()) << ports.status();
  if (!ports.ok()) served.server = nullptr;
  if (ports.ok()) served.ports = *ports;
  return served;
}

// A channel on a connection of its own (no subchannel shared with other
// channels to the same port).
std::unique_ptr<v1::AnomalyService::Stub> Connect(const Served& served) {
  grpc::ChannelArguments args;
  args.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);
  return v1::AnomalyService::NewStub(grpc::CreateCustomChannel(
      "127.0.0.1:" + std::to_string(served.ports.grpc),
      grpc::InsecureChannelCredentials(), args));
}

TEST(LimitsServerTest, OneStreamTooManyOnAConnectionIsRefusedNamingTheLimit) {
  service::ServerOptions options = InProcessOptions();
  options.limits.max_streams_per_connection = 3;
  Served tcp = Serve(options);
  ASSERT_NE(tcp.server, nullptr);
  auto stub = Connect(tcp);
  const std::vector<EpisodeRequest> requests =
      EpisodeStream(SampleEpisodes().episodes.at(0));

  std::vector<OpenStream> open;
  for (int i = 0; i < 3; ++i) open.push_back(Open(*stub, requests.front()));
  const grpc::Status refused = Refused(*stub, requests.front());
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_THAT(refused.error_message(),
              HasSubstr("limit --max-streams-per-connection (3) reached for "
                        "connection ipv4:127.0.0.1:"));
  EXPECT_THAT(Metrics(*tcp.server),
              HasSubstr("wentwrong_limit_refusals_total{limit=\"streams_per_"
                        "connection\"} 1"));

  // A second connection (another channel) has places of its own.
  auto other = Connect(tcp);
  OpenStream elsewhere = Open(*other, requests.front());
  EXPECT_TRUE(Close(elsewhere, 2).ok());

  // A stream that ended gives its place back (by the time the server no
  // longer counts it: the client may see the status before that).
  ASSERT_TRUE(Close(open.back(), 2).ok());
  open.pop_back();
  ASSERT_TRUE(WaitForOpenStreams(*tcp.server, 2));
  OpenStream again = Open(*stub, requests.front());
  EXPECT_TRUE(Close(again, 2).ok());
  for (OpenStream& stream : open) EXPECT_TRUE(Close(stream, 2).ok());
}

TEST(LimitsServerTest, AStreamFasterThanTheRateIsEndedNamingTheLimit) {
  service::ServerOptions options = InProcessOptions();
  // 5 messages at once, then one per 100 s: the episode (Start, its
  // observations, End) sent as fast as it can be is refused at the 6th.
  options.limits.max_messages_per_second_per_connection = 0.01;
  options.limits.message_burst_seconds = 500;
  Served tcp = Serve(options);
  ASSERT_NE(tcp.server, nullptr);
  auto stub = Connect(tcp);
  const std::vector<EpisodeRequest> requests =
      EpisodeStream(SampleEpisodes().episodes.at(0));
  ASSERT_GT(requests.size(), 10u);

  const StreamResult result = RunStream(*stub, requests);
  EXPECT_EQ(result.status.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_THAT(result.status.error_message(),
              HasSubstr("limit --max-messages-per-second-per-connection "
                        "(0.01, bursts of 5) reached for connection "
                        "ipv4:127.0.0.1:"));
  // The five messages taken were answered as usual, nothing else was; no
  // answer is a RequestError (the session's answers stay those of an
  // unlimited run, so that a resumed stream can pick them up).
  EXPECT_LE(result.responses.size(), 5u);
  for (const EpisodeResponse& response : result.responses) {
    EXPECT_NE(response.kind_case(), EpisodeResponse::kError)
        << response.ShortDebugString();
  }
  EXPECT_THAT(Metrics(*tcp.server),
              HasSubstr("wentwrong_limit_refusals_total{limit=\"messages_per_"
                        "second_per_connection\"} 1"));
}

TEST(LimitsServerTest, WithoutTokensEveryClientIsTheTokenAnonymous) {
  service::ServerOptions options = InProcessOptions();
  options.limits.max_streams_per_token = 2;
  Served tcp = Serve(options);
  ASSERT_NE(tcp.server, nullptr);
  const std::vector<EpisodeRequest> requests =
      EpisodeStream(SampleEpisodes().episodes.at(0));
  // Two connections, one stream each; a third stream on either is one too
  // many for the token.
  auto stub = Connect(tcp);
  auto other = Connect(tcp);
  OpenStream a = Open(*stub, requests.front());
  OpenStream b = Open(*other, requests.front());
  const grpc::Status refused = Refused(*other, requests.front());
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_EQ(refused.error_message(),
            "limit --max-streams-per-token (2) reached for token 'anonymous'");
  EXPECT_TRUE(Close(a, 2).ok());
  EXPECT_TRUE(Close(b, 2).ok());
}

TEST(LimitsServerTest, IdentifyIsChargedOneMessageOverGrpcAndHttp) {
  service::ServerOptions options = InProcessOptions();
  options.http_address = "127.0.0.1:0";
  // Two messages at once for the token, then one per 1000 s.
  options.limits.max_messages_per_second_per_token = 0.001;
  options.limits.message_burst_seconds = 2000;
  Served tcp = Serve(options);
  ASSERT_NE(tcp.server, nullptr);
  const Episode& episode = SampleEpisodes().episodes.at(0);
  auto stub = Connect(tcp);
  std::string json;
  ASSERT_TRUE(google::protobuf::util::MessageToJsonString(
                  EpisodeIdentifyRequest(episode), &json)
                  .ok());
  httplib::Client http("127.0.0.1", tcp.ports.http);

  {
    grpc::ClientContext context;
    v1::IdentifyResponse response;
    const grpc::Status status =
        stub->Identify(&context, EpisodeIdentifyRequest(episode), &response);
    EXPECT_TRUE(status.ok()) << status.error_message();
  }
  httplib::Result first = http.Post("/v1/identify", json, "application/json");
  ASSERT_TRUE(first);
  EXPECT_EQ(first->status, 200) << first->body;
  httplib::Result second = http.Post("/v1/identify", json, "application/json");
  ASSERT_TRUE(second);
  EXPECT_EQ(second->status, 429);
  EXPECT_THAT(second->body, HasSubstr("RESOURCE_EXHAUSTED"));
  EXPECT_THAT(second->body,
              HasSubstr("limit --max-messages-per-second-per-token (0.001, "
                        "bursts of 2) reached for token 'anonymous'"));
  {
    grpc::ClientContext context;
    v1::IdentifyResponse response;
    const grpc::Status status =
        stub->Identify(&context, EpisodeIdentifyRequest(episode), &response);
    EXPECT_EQ(status.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  }
  // A stream's Start is a message too.
  const StreamResult stream = RunStream(*stub, EpisodeStream(episode));
  EXPECT_EQ(stream.status.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_TRUE(stream.responses.empty());
  EXPECT_THAT(Metrics(*tcp.server),
              HasSubstr("wentwrong_limit_refusals_total{limit=\"messages_per_"
                        "second_per_token\"} 3"));
}

}  // namespace
}  // namespace wentwrong::testing
