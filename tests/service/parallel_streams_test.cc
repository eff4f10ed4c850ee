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

}  // namespace
}  // namespace wentwrong::testing
