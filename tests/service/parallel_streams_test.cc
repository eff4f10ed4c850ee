// Many streams at once get the answers one stream at a time gets.
#include <chrono>
#include <memory>
#include <thread>
#include <vector>

#include "google/protobuf/util/message_differencer.h"
#include "gtest/gtest.h"
#include "service/server.h"
#include "tests/sanitizer_build.h"
#include "tests/service/server_test_util.h"
#include "tests/service/test_models.h"

namespace wentwrong::testing {
namespace {

using google::protobuf::util::MessageDifferencer;

// Under ThreadSanitizer (where 16 threads took 274 s on two cores) four
// threads still stream side by side on every core.
constexpr int kThreads = kThreadSanitizer ? 4 : 16;
constexpr size_t kEpisodesPerThread = 3;

TEST(ParallelStreamsTest, ParallelAnswersEqualSerialAnswers) {
  std::unique_ptr<service::Server> server = StartServer(InProcessOptions());
  ASSERT_NE(server, nullptr);
  auto stub = v1::AnomalyService::NewStub(server->InProcessChannel());
  const std::vector<Episode>& episodes = SampleEpisodes().episodes;

  std::vector<StreamResult> serial;
  for (const Episode& episode : episodes) {
    serial.push_back(RunStream(*stub, EpisodeStream(episode)));
    ASSERT_TRUE(serial.back().status.ok());
  }

  // Each thread streams three episodes, starting at a different one.
  std::vector<std::vector<StreamResult>> parallel(
      kThreads, std::vector<StreamResult>(episodes.size()));
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&, t] {
      for (size_t k = 0; k < kEpisodesPerThread; ++k) {
        const size_t e = (t + 3 * k) % episodes.size();
        parallel[t][e] = RunStream(*stub, EpisodeStream(episodes[e]));
      }
    });
  }
  for (std::thread& thread : threads) thread.join();

  for (int t = 0; t < kThreads; ++t) {
    for (size_t k = 0; k < kEpisodesPerThread; ++k) {
      const size_t e = (t + 3 * k) % episodes.size();
      const StreamResult& got = parallel[t][e];
      ASSERT_TRUE(got.status.ok()) << got.status.error_message();
      ASSERT_EQ(got.responses.size(), serial[e].responses.size());
      for (size_t i = 0; i < got.responses.size(); ++i) {
        ASSERT_TRUE(MessageDifferencer::Equals(got.responses[i],
                                               serial[e].responses[i]))
            << "thread " << t << ", episode " << e << ", answer " << i;
      }
    }
  }
  // Every slot is released once gRPC is done with the streams.
  for (int i = 0; i < 500 && server->core().open_sessions() > 0; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  EXPECT_EQ(server->core().open_sessions(), 0u);
}

// Start, End and the identification at the first detection made on the
// work pool (--work-threads) answer what inline handling answers, in the
// same order, with many streams at once.
TEST(ParallelStreamsTest, TheWorkPoolAnswersWhatInlineHandlingAnswers) {
  service::ServerOptions inline_options = InProcessOptions();
  inline_options.work_threads = 0;
  std::unique_ptr<service::Server> inline_server = StartServer(inline_options);
  ASSERT_NE(inline_server, nullptr);
  service::ServerOptions pool_options = InProcessOptions();
  pool_options.work_threads = 2;
  std::unique_ptr<service::Server> pool_server = StartServer(pool_options);
  ASSERT_NE(pool_server, nullptr);
  auto inline_stub =
      v1::AnomalyService::NewStub(inline_server->InProcessChannel());
  auto pool_stub = v1::AnomalyService::NewStub(pool_server->InProcessChannel());
  const std::vector<Episode>& episodes = SampleEpisodes().episodes;

  std::vector<StreamResult> want;
  int detections = 0;
  for (const Episode& episode : episodes) {
    want.push_back(RunStream(*inline_stub, EpisodeStream(episode)));
    ASSERT_TRUE(want.back().status.ok());
    for (const v1::EpisodeResponse& r : want.back().responses) {
      detections +=
          r.has_identification() &&
          r.identification().trigger() == v1::Identification::TRIGGER_DETECTION;
    }
  }
  ASSERT_GT(detections, 0) << "no episode detects: the deferral is not run";

  std::vector<StreamResult> got(episodes.size());
  std::vector<std::thread> threads;
  for (size_t e = 0; e < episodes.size(); ++e) {
    threads.emplace_back(
        [&, e] { got[e] = RunStream(*pool_stub, EpisodeStream(episodes[e])); });
  }
  for (std::thread& thread : threads) thread.join();
  for (size_t e = 0; e < episodes.size(); ++e) {
    ASSERT_TRUE(got[e].status.ok()) << got[e].status.error_message();
    ASSERT_EQ(got[e].responses.size(), want[e].responses.size()) << e;
    for (size_t i = 0; i < got[e].responses.size(); ++i) {
      ASSERT_TRUE(
          MessageDifferencer::Equals(got[e].responses[i], want[e].responses[i]))
          << "episode " << e << ", answer " << i;
    }
  }
}

}  // namespace
}  // namespace wentwrong::testing
