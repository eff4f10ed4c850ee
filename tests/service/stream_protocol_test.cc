// Protocol errors over a real channel (TCP on loopback): bytes that do not
// parse end a call with INVALID_ARGUMENT (never a clean End), and a client
// that never reads is told DEADLINE_EXCEEDED when the idle reaper ends it.
#include <chrono>
#include <future>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "gmock/gmock.h"
#include "grpcpp/generic/generic_stub.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "service/server.h"
#include "tests/service/server_test_util.h"
#include "tests/service/test_models.h"

namespace wentwrong::testing {
namespace {

using ::testing::HasSubstr;

constexpr char kStream[] = "/wentwrong.v1.AnomalyService/StreamEpisode";
constexpr char kIdentify[] = "/wentwrong.v1.AnomalyService/Identify";
constexpr char kListModels[] = "/wentwrong.v1.AnomalyService/ListModels";

// Bytes that are no protobuf message: field 1, length-delimited, with a
// length far past the end.
grpc::ByteBuffer Garbage() {
  static const std::string bytes("\x0a\xff\xff\xff\x0f garbage", 13);
  grpc::Slice slice(bytes);
  return grpc::ByteBuffer(&slice, 1);
}

grpc::ByteBuffer Bytes(const google::protobuf::Message& message) {
  const std::string bytes = message.SerializeAsString();
  grpc::Slice slice(bytes);
  return grpc::ByteBuffer(&slice, 1);
}

bool Parse(const grpc::ByteBuffer& buffer, google::protobuf::Message* message) {
  std::vector<grpc::Slice> slices;
  if (!buffer.Dump(&slices).ok()) return false;
  std::string bytes;
  for (const grpc::Slice& s : slices) {
    bytes.append(reinterpret_cast<const char*>(s.begin()), s.size());
  }
  return message->ParseFromString(bytes);
}

// A StreamEpisode call that sends raw bytes (grpc::GenericStub), one
// operation at a time on its own completion queue.
class RawStream {
 public:
  explicit RawStream(const std::shared_ptr<grpc::Channel>& channel)
      : stub_(channel) {
    context_.set_deadline(std::chrono::system_clock::now() +
                          std::chrono::seconds(30));
    call_ = stub_.PrepareCall(&context_, kStream, &cq_);
    call_->StartCall(Tag(1));
    EXPECT_TRUE(Await(1));
  }
  ~RawStream() {
    cq_.Shutdown();
    void* tag;
    bool ok;
    while (cq_.Next(&tag, &ok)) {
    }
  }
  bool Write(const grpc::ByteBuffer& bytes) {
    call_->Write(bytes, Tag(2));
    return Await(2);
  }
  bool WritesDone() {
    call_->WritesDone(Tag(5));
    return Await(5);
  }
  bool Read(grpc::ByteBuffer* bytes) {
    call_->Read(bytes, Tag(3));
    return Await(3);
  }
  // Reads every answer left, then the status.
  grpc::Status Finish(std::vector<v1::EpisodeResponse>* answers) {
    grpc::ByteBuffer bytes;
    while (Read(&bytes)) {
      v1::EpisodeResponse& r = answers->emplace_back();
      EXPECT_TRUE(Parse(bytes, &r));
    }
    grpc::Status status;
    call_->Finish(&status, Tag(4));
    EXPECT_TRUE(Await(4));
    return status;
  }

 private:
  static void* Tag(intptr_t i) { return reinterpret_cast<void*>(i); }
  bool Await(intptr_t want) {
    void* tag = nullptr;
    bool ok = false;
    EXPECT_TRUE(cq_.Next(&tag, &ok));
    EXPECT_EQ(tag, Tag(want));
    return ok;
  }

  grpc::GenericStub stub_;
  grpc::ClientContext context_;
  grpc::CompletionQueue cq_;
  std::unique_ptr<grpc::GenericClientAsyncReaderWriter> call_;
};

grpc::Status UnaryCall(const std::shared_ptr<grpc::Channel>& channel,
                       const char* method, const grpc::ByteBuffer& request) {
  grpc::GenericStub stub(channel);
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() +
                       std::chrono::seconds(30));
  grpc::ByteBuffer response;
  std::promise<grpc::Status> done;
  stub.UnaryCall(&context, method, grpc::StubOptions(), &request, &response,
                 [&done](grpc::Status s) { done.set_value(std::move(s)); });
  return done.get_future().get();
}

// The value of a series of the server's metrics, -1 when it is absent.
double MetricValue(service::Server& server, const std::string& series) {
  const std::string text = server.metrics().Serialize();
  const size_t at = text.find(series + " ");
  if (at == std::string::npos) return -1;
  return std::stod(text.substr(at + series.size() + 1));
}

class StreamProtocolTest : public ::testing::Test {
 protected:
  void SetUp() override {
    tcp_ = StartTcpServer(InProcessOptions());
    ASSERT_NE(tcp_.server, nullptr);
  }
  double Malformed(const char* method) {
    return MetricValue(
        *tcp_.server,
        std::string("wentwrong_malformed_messages_total{method=\"") + method +
            "\"}");
  }

  TcpServer tcp_;
};

TEST_F(StreamProtocolTest, AMalformedRequestMidStreamIsAnErrorNotAnEnd) {
  const std::vector<v1::EpisodeRequest> requests =
      EpisodeStream(SampleEpisodes().episodes.at(0));
  RawStream stream(tcp_.channel);
  ASSERT_TRUE(stream.Write(Bytes(requests.at(0))));  // Start
  ASSERT_TRUE(stream.Write(Bytes(requests.at(1))));  // an observation
  ASSERT_TRUE(stream.Write(Garbage()));
  std::vector<v1::EpisodeResponse> answers;
  const grpc::Status status = stream.Finish(&answers);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT)
      << status.error_message();
  EXPECT_THAT(status.error_message(), HasSubstr("after seq 2"));
  EXPECT_THAT(status.error_message(),
              HasSubstr("does not parse as wentwrong.v1.EpisodeRequest"));
  // SessionInfo and perhaps the observation's step (an error ends the
  // stream at once, dropping answers not yet written); never an
  // Identification of a truncated episode.
  ASSERT_GE(answers.size(), 1u);
  ASSERT_LE(answers.size(), 2u);
  EXPECT_TRUE(answers[0].has_session());
  for (const v1::EpisodeResponse& a : answers) {
    EXPECT_FALSE(a.has_identification());
  }
  EXPECT_EQ(Malformed("StreamEpisode"), 1);
}

TEST_F(StreamProtocolTest, AMalformedFirstRequestIsAnError) {
  RawStream stream(tcp_.channel);
  ASSERT_TRUE(stream.Write(Garbage()));
  std::vector<v1::EpisodeResponse> answers;
  const grpc::Status status = stream.Finish(&answers);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(status.error_message(), HasSubstr("as the first request"));
  EXPECT_TRUE(answers.empty());
}

TEST_F(StreamProtocolTest, AHalfCloseStillAnswersAsEnd) {
  const std::vector<v1::EpisodeRequest> requests =
      EpisodeStream(SampleEpisodes().episodes.at(0));
  RawStream stream(tcp_.channel);
  ASSERT_TRUE(stream.Write(Bytes(requests.at(0))));
  ASSERT_TRUE(stream.Write(Bytes(requests.at(1))));
  ASSERT_TRUE(stream.WritesDone());
  std::vector<v1::EpisodeResponse> answers;
  const grpc::Status status = stream.Finish(&answers);
  EXPECT_TRUE(status.ok()) << status.error_message();
  ASSERT_EQ(answers.size(), 3u);
  EXPECT_TRUE(answers[2].has_identification());
  EXPECT_EQ(answers[2].identification().trigger(),
            v1::Identification::TRIGGER_END);
  EXPECT_EQ(Malformed("StreamEpisode"), 0);
}

TEST_F(StreamProtocolTest, MalformedUnaryRequestsAreInvalidArgument) {
  const grpc::Status identify = UnaryCall(tcp_.channel, kIdentify, Garbage());
  EXPECT_EQ(identify.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(identify.error_message(),
              HasSubstr("does not parse as wentwrong.v1.IdentifyRequest"));
  const grpc::Status list = UnaryCall(tcp_.channel, kListModels, Garbage());
  EXPECT_EQ(list.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(list.error_message(),
              HasSubstr("does not parse as wentwrong.v1.ListModelsRequest"));
  EXPECT_EQ(Malformed("Identify"), 1);
  EXPECT_EQ(Malformed("ListModels"), 1);
  // Well-formed bytes are answered as before.
  EXPECT_TRUE(
      UnaryCall(tcp_.channel, kListModels, Bytes(v1::ListModelsRequest()))
          .ok());
  EXPECT_TRUE(
      UnaryCall(tcp_.channel, kIdentify,
                Bytes(EpisodeIdentifyRequest(SampleEpisodes().episodes.at(0))))
          .ok());
}

TEST_F(StreamProtocolTest, MalformedHistoryAndFeedbackAreInvalidArgument) {
  for (const char* method : {"ListHistory", "GetHistory", "Feedback"}) {
    SCOPED_TRACE(method);
    const grpc::Status status = UnaryCall(
        tcp_.channel,
        (std::string("/wentwrong.v1.AnomalyService/") + method).c_str(),
        Garbage());
    EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_THAT(status.error_message(),
                HasSubstr(std::string("does not parse as wentwrong.v1.") +
                          method + "Request"));
    EXPECT_EQ(Malformed(method), 1);
  }
}

TEST(StreamIdleTest, AClientThatNeverReadsIsToldDeadlineExceeded) {
  service::ServerOptions options = InProcessOptions();
  options.idle_timeout_s = 1;
  TcpServer tcp = StartTcpServer(options);
  ASSERT_NE(tcp.server, nullptr);
  // A channel with small windows, so that the unread answers fill them
  // soon.
  grpc::ChannelArguments args;
  args.SetInt(GRPC_ARG_HTTP2_BDP_PROBE, 0);
  args.SetInt(GRPC_ARG_HTTP2_STREAM_LOOKAHEAD_BYTES, 1024);
  std::shared_ptr<grpc::Channel> channel =
      grpc::CreateCustomChannel("127.0.0.1:" + std::to_string(tcp.ports.grpc),
                                grpc::InsecureChannelCredentials(), args);
  std::unique_ptr<v1::AnomalyService::Stub> stub =
      v1::AnomalyService::NewStub(channel);
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() +
                       std::chrono::seconds(60));
  auto stream = stub->StreamEpisode(&context);
  const std::vector<v1::EpisodeRequest> episode =
      EpisodeStream(SampleEpisodes().episodes.at(0));
  // Write observations and never read: the answers back up, the server
  // stops reading, and the writer blocks until the stream ends.
  std::thread writer([&] {
    if (!stream->Write(episode.at(0))) return;
    v1::EpisodeRequest r = episode.at(1);
    for (int i = 0; i < 20'000; ++i) {
      r.set_seq(2 + i);
      r.mutable_observation()->set_t(0.1 * i);
      if (!stream->Write(r)) return;
    }
  });
  writer.join();

  // Reading now, the client gets the answers the transport holds, then
  // the status.
  v1::EpisodeResponse answer;
  while (stream->Read(&answer)) {
  }
  const grpc::Status status = stream->Finish();
  EXPECT_EQ(status.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED)
      << status.error_code() << " " << status.error_message();
  // The server's reaper said so, not the client's own deadline.
  EXPECT_EQ(status.error_message(), "idle for 1 s (--idle-timeout)");
  // Counted when gRPC is done with the stream, which may be after the
  // client has its status.
  for (int i = 0; i < 500 && tcp.server->open_streams() > 0; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  EXPECT_THAT(tcp.server->metrics().Serialize(),
              HasSubstr("wentwrong_episodes_total{outcome=\"idle\"} 1"));
}

}  // namespace
}  // namespace wentwrong::testing
