// Maximum connection age over a real TCP port: the server sends a client's
// connection GOAWAY once it is older than --max-connection-age, streams
// started later on the same channel go on a new connection, and a stream
// running across the age limit finishes within --max-connection-age-grace
// (or, as gRPC 1.51 now and then does, is reset in a way the client may
// retry, and its resumption finishes the episode).
#include <chrono>
#include <iostream>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "clients/cpp/resilient_stream.h"
#include "gtest/gtest.h"
#include "service/server.h"
#include "tests/service/server_test_util.h"
#include "tests/service/test_models.h"

namespace wentwrong::testing {
namespace {

using v1::EpisodeRequest;
using v1::EpisodeResponse;

std::chrono::system_clock::time_point In(double seconds) {
  return std::chrono::system_clock::now() +
         std::chrono::milliseconds(static_cast<int>(seconds * 1000));
}

TEST(ConnectionAgeTest, OldConnectionsGoAwayWhileTheirStreamsFinish) {
  // The requests first: the connection's age counts from its start, and
  // reading the sample is slow under the sanitizers.
  const std::vector<EpisodeRequest> requests =
      EpisodeStream(SampleEpisodes().episodes.at(0));
  service::ServerOptions options = InProcessOptions();
  // Time enough for a stream to start first, under the sanitizers too.
  options.max_connection_age_s = 2;
  options.max_connection_age_grace_s = 30;
  TcpServer tcp = StartTcpServer(options);
  ASSERT_NE(tcp.server, nullptr);
  std::shared_ptr<grpc::Channel> channel = tcp.channel;
  auto stub = v1::AnomalyService::NewStub(channel);

  // A stream opened on the first connection.
  grpc::ClientContext context;
  auto running = stub->StreamEpisode(&context);
  EpisodeResponse response;
  ASSERT_TRUE(running->Write(requests.front()));
  ASSERT_TRUE(running->Read(&response));
  ASSERT_EQ(response.kind_case(), EpisodeResponse::kSession);
  ASSERT_EQ(channel->GetState(false), GRPC_CHANNEL_READY);

  // The server's GOAWAY takes the channel off its connection while the
  // stream still runs on it (without a max age this wait fails).
  ASSERT_TRUE(channel->WaitForStateChange(GRPC_CHANNEL_READY, In(20)))
      << "the connection was not closed by the server";

  // A stream started later on the same channel works (a new connection).
  const StreamResult later = RunStream(*stub, requests);
  ASSERT_TRUE(later.status.ok()) << later.status.error_message();
  ASSERT_FALSE(later.responses.empty());
  EXPECT_EQ(later.responses.back().kind_case(),
            EpisodeResponse::kIdentification);

  // The stream that ran across the age limit is answered to its End.
  std::vector<EpisodeResponse> answers;
  std::thread reader([&] {
    EpisodeResponse answer;
    while (running->Read(&answer)) answers.push_back(answer);
  });
  for (size_t i = 1; i < requests.size(); ++i) {
    ASSERT_TRUE(running->Write(requests[i])) << "request " << i;
  }
  running->WritesDone();
  reader.join();
  const grpc::Status status = running->Finish();
  if (!status.ok()) {
    // gRPC sometimes resets the old connection within the grace ("recvmsg:
    // Connection reset by peer", about one run in eight on a loaded
    // machine). A client must be able to tell that it may retry, and
    // resuming the stream must finish the episode.
    ASSERT_TRUE(client::IsRetryable(status))
        << status.error_code() << " " << status.error_message();
    std::cerr << "the old connection was reset within the grace ("
              << status.error_message() << "); resuming the stream\n";
    std::vector<EpisodeRequest> resent = requests;
    v1::Resume* resume =
        resent.front().mutable_start()->mutable_options()->mutable_resume();
    resume->set_answers_received(answers.size());
    resume->set_model_version(response.session().model_version());
    const StreamResult resumed = RunStream(*stub, resent);
    ASSERT_TRUE(resumed.status.ok()) << resumed.status.error_message();
    answers.insert(answers.end(), resumed.responses.begin() + 1,
                   resumed.responses.end());
  }
  ASSERT_FALSE(answers.empty());
  EXPECT_EQ(answers.size(), later.responses.size() - 1);
  EXPECT_EQ(answers.back().kind_case(), EpisodeResponse::kIdentification);
  EXPECT_EQ(answers.back().identification().trigger(),
            v1::Identification::TRIGGER_END);
}

TEST(ConnectionAgeTest, StreamsPastTheGraceAreCut) {
  service::ServerOptions options = InProcessOptions();
  // Time enough for the stream to start, under the sanitizers too; then
  // it is cut half a second after the age.
  options.max_connection_age_s = 2;
  options.max_connection_age_grace_s = 0.5;
  const std::vector<EpisodeRequest> requests =
      EpisodeStream(SampleEpisodes().episodes.at(0));
  TcpServer tcp = StartTcpServer(options);
  ASSERT_NE(tcp.server, nullptr);
  auto stub = v1::AnomalyService::NewStub(tcp.channel);

  // A stream that stays open, sending nothing, past the age and its grace.
  grpc::ClientContext context;
  context.set_deadline(In(20));
  auto stalled = stub->StreamEpisode(&context);
  EpisodeResponse response;
  ASSERT_TRUE(stalled->Write(requests.front()));
  ASSERT_TRUE(stalled->Read(&response));
  while (stalled->Read(&response)) {
  }
  const grpc::Status status = stalled->Finish();
  EXPECT_EQ(status.error_code(), grpc::StatusCode::UNAVAILABLE)
      << status.error_message();
}

}  // namespace
}  // namespace wentwrong::testing
