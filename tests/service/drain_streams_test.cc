// A drain (what SIGTERM does) with 500 StreamEpisode streams open: every
// stream either finishes with its End identification or is told
// UNAVAILABLE "draining" with the retry hint, and new streams are refused
// the same way.
#include <atomic>
#include <condition_variable>
#include <iostream>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "gtest/gtest.h"
#include "service/server.h"
#include "tests/service/server_test_util.h"
#include "tests/service/test_models.h"

namespace wentwrong::testing {
namespace {

using v1::EpisodeRequest;
using v1::EpisodeResponse;

constexpr int kStreams = 500;

// What one stream saw.
struct Outcome {
  bool opened = false;  // Start answered with SessionInfo
  grpc::Status status;
  std::string pushback;  // the grpc-retry-pushback-ms trailer, if any
  std::vector<EpisodeResponse> responses;
};

std::string Pushback(const grpc::ClientContext& context) {
  const auto& trailers = context.GetServerTrailingMetadata();
  auto it = trailers.find(service::ServiceCore::kRetryPushbackKey);
  return it == trailers.end()
             ? ""
             : std::string(it->second.data(), it->second.size());
}

bool FinishedWithEnd(const Outcome& outcome) {
  return outcome.status.ok() && !outcome.responses.empty() &&
         outcome.responses.back().kind_case() ==
             EpisodeResponse::kIdentification &&
         outcome.responses.back().identification().trigger() ==
             v1::Identification::TRIGGER_END;
}

bool ToldToRetry(const Outcome& outcome) {
  return outcome.status.error_code() == grpc::StatusCode::UNAVAILABLE &&
         outcome.status.error_message().find("draining") != std::string::npos &&
         outcome.pushback ==
             std::to_string(service::ServiceCore::kDrainRetryPushbackMs);
}

// Small gates the stream threads wait at.
class Gate {
 public:
  void Open() {
    {
      std::lock_guard<std::mutex> lock(mu_);
      open_ = true;
    }
    changed_.notify_all();
  }
  void Wait() {
    std::unique_lock<std::mutex> lock(mu_);
    changed_.wait(lock, [this] { return open_; });
  }

 private:
  std::mutex mu_;
  std::condition_variable changed_;
  bool open_ = false;
};

TEST(DrainStreamsTest, FiveHundredStreamsFinishOrAreToldToRetry) {
  // Over TCP, as a robot connects (the statuses of streams ended at the
  // timeout are on the wire before the server closes its connections).
  service::ServerOptions options = InProcessOptions();
  options.drain_timeout_s = 1.5;
  // Telling 500 streams takes well under the default 5 s here, but not
  // under ThreadSanitizer on two cores; the wait ends once they are told.
  options.drain_tell_timeout_s = 60;
  TcpServer tcp = StartTcpServer(options);
  ASSERT_NE(tcp.server, nullptr);
  auto stub = v1::AnomalyService::NewStub(tcp.channel);
  // A whole episode, and a short one (Start, 10 observations, End) that
  // can finish within the drain's timeout.
  const std::vector<EpisodeRequest> whole =
      EpisodeStream(SampleEpisodes().episodes.at(0));
  ASSERT_GT(whole.size(), 12u);
  std::vector<EpisodeRequest> shortened(whole.begin(), whole.begin() + 11);
  shortened.push_back(whole.back());
  shortened.back().set_seq(12);

  // Once the drain began, streams 0, 3, 6, ... send a short episode,
  // streams 2, 5, 8, ... a whole one (answers are being written when the
  // timeout ends them), and streams 1, 4, 7, ... stay open without a word,
  // so the drain's timeout must end them.
  std::vector<Outcome> outcomes(kStreams);
  std::atomic<int> started{0};
  Gate drain_started;
  std::vector<std::thread> threads;
  for (int i = 0; i < kStreams; ++i) {
    threads.emplace_back([&, i] {
      Outcome& outcome = outcomes[i];
      grpc::ClientContext context;
      auto stream = stub->StreamEpisode(&context);
      const std::vector<EpisodeRequest>& requests =
          i % 3 == 0 ? shortened : whole;
      EpisodeRequest start = requests.front();
      start.mutable_start()->set_episode_id("drain-" + std::to_string(i));
      EpisodeResponse response;
      outcome.opened = stream->Write(start) && stream->Read(&response) &&
                       response.kind_case() == EpisodeResponse::kSession;
      started.fetch_add(1);
      drain_started.Wait();
      std::thread writer;
      if (i % 3 != 1) {
        writer = std::thread([&] {
          for (size_t r = 1; r < requests.size(); ++r) {
            if (!stream->Write(requests[r])) break;  // the stream ended
          }
          stream->WritesDone();
        });
      }
      while (stream->Read(&response)) outcome.responses.push_back(response);
      if (writer.joinable()) writer.join();
      outcome.status = stream->Finish();
      outcome.pushback = Pushback(context);
    });
  }
  while (started.load() < kStreams) std::this_thread::yield();
  EXPECT_EQ(tcp.server->open_streams(), static_cast<size_t>(kStreams));

  std::atomic<bool> drained{true};
  std::thread drainer([&] { drained = tcp.server->Drain(); });
  while (!tcp.server->core().draining()) std::this_thread::yield();

  // A new stream during the drain is refused with the hint.
  {
    grpc::ClientContext context;
    auto refused = stub->StreamEpisode(&context);
    EpisodeResponse response;
    refused->Write(shortened.front());
    refused->WritesDone();
    while (refused->Read(&response)) {
    }
    Outcome outcome;
    outcome.status = refused->Finish();
    outcome.pushback = Pushback(context);
    EXPECT_TRUE(ToldToRetry(outcome))
        << outcome.status.error_message() << " pushback " << outcome.pushback;
  }
  drain_started.Open();
  for (std::thread& thread : threads) thread.join();
  drainer.join();
  EXPECT_FALSE(drained);  // the silent streams outlived the timeout

  int finished = 0;
  int told = 0;
  for (int i = 0; i < kStreams; ++i) {
    const Outcome& outcome = outcomes[i];
    ASSERT_TRUE(outcome.opened) << "stream " << i;
    if (i % 3 == 1) {
      EXPECT_TRUE(ToldToRetry(outcome))
          << "stream " << i << ": " << outcome.status.error_code() << " "
          << outcome.status.error_message() << " pushback '" << outcome.pushback
          << "'";
    } else {
      EXPECT_TRUE(FinishedWithEnd(outcome) || ToldToRetry(outcome))
          << "stream " << i << ": " << outcome.status.error_code() << " "
          << outcome.status.error_message() << " pushback '" << outcome.pushback
          << "'";
      finished += FinishedWithEnd(outcome) ? 1 : 0;
      told += ToldToRetry(outcome) ? 1 : 0;
    }
  }
  std::cout << "of the streams that sent: " << finished
            << " finished with End, " << told << " were told to retry\n";
}

}  // namespace
}  // namespace wentwrong::testing
