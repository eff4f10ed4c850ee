// Draining: running streams finish, new ones are refused, readiness drops;
// streams still running at --drain-timeout are ended (with UNAVAILABLE and
// a retry hint over TCP: drain_streams_test.cc).
#include <atomic>
#include <chrono>
#include <memory>
#include <thread>
#include <utility>
#include <vector>

#include "gmock/gmock.h"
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

class DrainTest : public ::testing::Test {
 protected:
  void Start(double drain_timeout_s) {
    service::ServerOptions options = InProcessOptions();
    // Over TCP, as robots connect: gRPC's in-process transport, closed by
    // the drain's shutdown, now and then lost the status of a stream that
    // had just finished ("Transport closed", seen once in about 20 runs
    // under load), where a TCP connection is closed only after it is sent.
    options.http_address = "127.0.0.1:0";
    options.drain_timeout_s = drain_timeout_s;
    TcpServer tcp = StartTcpServer(options);
    ASSERT_NE(tcp.server, nullptr);
    server_ = std::move(tcp.server);
    client_ = std::make_unique<httplib::Client>("127.0.0.1", tcp.ports.http);
    stub_ = v1::AnomalyService::NewStub(tcp.channel);
  }

  void DrainInBackground() {
    drainer_ = std::thread([this] { drained_ = server_->Drain(); });
    for (int i = 0; i < 500 && !server_->core().draining(); ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    ASSERT_TRUE(server_->core().draining());
  }

  void TearDown() override {
    if (drainer_.joinable()) drainer_.join();
  }

  std::unique_ptr<service::Server> server_;
  std::unique_ptr<httplib::Client> client_;
  std::unique_ptr<v1::AnomalyService::Stub> stub_;
  std::thread drainer_;
  std::atomic<bool> drained_{false};
};

TEST_F(DrainTest, RunningStreamsFinishAndNewOnesAreUnavailable) {
  Start(/*drain_timeout_s=*/30);
  const Episode& episode = SampleEpisodes().episodes.at(0);
  const std::vector<EpisodeRequest> requests = EpisodeStream(episode);

  grpc::ClientContext context;
  auto running = stub_->StreamEpisode(&context);
  EpisodeResponse response;
  ASSERT_TRUE(running->Write(requests.front()));
  ASSERT_TRUE(running->Read(&response));
  ASSERT_EQ(response.kind_case(), EpisodeResponse::kSession);

  DrainInBackground();
  httplib::Result ready = client_->Get("/readyz");
  ASSERT_TRUE(ready);
  EXPECT_EQ(ready->status, 503);
  EXPECT_THAT(ready->body, HasSubstr("draining"));

  StreamResult refused = RunStream(*stub_, requests);
  EXPECT_EQ(refused.status.error_code(), grpc::StatusCode::UNAVAILABLE);
  EXPECT_THAT(refused.status.error_message(), HasSubstr("draining"));

  // The running stream is answered to the end.
  std::vector<EpisodeResponse> answers;
  std::thread reader([&] {
    EpisodeResponse answer;
    while (running->Read(&answer)) answers.push_back(answer);
  });
  for (size_t i = 1; i < requests.size(); ++i) {
    ASSERT_TRUE(running->Write(requests[i]));
  }
  running->WritesDone();
  reader.join();
  grpc::Status status = running->Finish();
  EXPECT_TRUE(status.ok()) << status.error_message();
  ASSERT_FALSE(answers.empty());
  EXPECT_EQ(answers.back().kind_case(), EpisodeResponse::kIdentification);
  EXPECT_EQ(answers.back().identification().trigger(),
            v1::Identification::TRIGGER_END);

  drainer_.join();
  EXPECT_TRUE(drained_);
}

TEST_F(DrainTest, StreamsStillRunningAtTheTimeoutAreEnded) {
  Start(/*drain_timeout_s=*/0.2);
  const std::vector<EpisodeRequest> requests =
      EpisodeStream(SampleEpisodes().episodes.at(0));
  grpc::ClientContext context;
  auto running = stub_->StreamEpisode(&context);
  EpisodeResponse response;
  ASSERT_TRUE(running->Write(requests.front()));
  ASSERT_TRUE(running->Read(&response));

  DrainInBackground();
  drainer_.join();
  EXPECT_FALSE(drained_);
  while (running->Read(&response)) {
  }
  EXPECT_FALSE(running->Finish().ok());
}

}  // namespace
}  // namespace wentwrong::testing
