// Sessions on many threads at once, with no gRPC in between: what they
// share (the immutable model set, the metrics, the registry being reloaded)
// is safe to share. `make test-tsan` runs this under ThreadSanitizer, which
// sees every synchronisation here (gRPC's, in Debian's uninstrumented
// library, it cannot).
#include <gtest/gtest.h>
#include <unistd.h>

#include <atomic>
#include <filesystem>
#include <string>
#include <thread>
#include <vector>

#include "google/protobuf/util/message_differencer.h"
#include "prometheus/metric_family.h"
#include "service/metrics.h"
#include "service/serving_models.h"
#include "service/session.h"
#include "tests/service/test_models.h"

namespace wentwrong::service {
namespace {

namespace fs = std::filesystem;
using google::protobuf::util::MessageDifferencer;
using testing::SampleEpisodes;
using testing::TestModels;

constexpr int kThreads = 4;

// The value of the unlabelled counter `name` in `metrics`' registry; -1
// when it is not registered.
double CounterValue(const Metrics& metrics, const std::string& name) {
  for (const prometheus::MetricFamily& family : metrics.registry()->Collect()) {
    if (family.name != name) continue;
    double sum = 0;
    for (const prometheus::ClientMetric& metric : family.metric) {
      sum += metric.counter.value;
    }
    return sum;
  }
  return -1;
}

std::vector<v1::IdentifyRequest> SampleRequests() {
  std::vector<v1::IdentifyRequest> requests;
  for (const Episode& e : SampleEpisodes().episodes) {
    v1::IdentifyRequest r = testing::IdentifyRequestFor(e);
    r.set_include_steps(true);
    requests.push_back(std::move(r));
  }
  return requests;
}

TEST(ConcurrencyTest, ParallelSessionsOnOneModelSetAnswerAsSerialOnes) {
  const std::vector<v1::IdentifyRequest> requests = SampleRequests();
  std::vector<v1::IdentifyResponse> serial;
  for (const v1::IdentifyRequest& r : requests) {
    absl::StatusOr<v1::IdentifyResponse> answer =
        RunIdentify(r, TestModels(), SessionOptions{});
    ASSERT_TRUE(answer.ok()) << answer.status();
    serial.push_back(*std::move(answer));
  }
  Metrics metrics;
  std::atomic<int> mismatches{0};
  std::atomic<bool> done{false};
  std::vector<std::thread> threads;
  for (int i = 0; i < kThreads; ++i) {
    threads.emplace_back([&, i] {
      std::unique_ptr<SessionObserver> observer = metrics.NewSessionObserver();
      for (size_t k = 0; k < requests.size(); ++k) {
        const size_t j = (k + i) % requests.size();
        absl::StatusOr<v1::IdentifyResponse> answer = RunIdentify(
            requests[j], TestModels(), SessionOptions{}, observer.get());
        if (!answer.ok() || !MessageDifferencer::Equals(*answer, serial[j])) {
          ++mismatches;
        }
      }
    });
  }
  // A scrape while the sessions run.
  std::thread scraper([&] {
    while (!done.load()) {
      EXPECT_NE(metrics.Serialize().find("wentwrong_observations_total"),
                std::string::npos);
    }
  });
  for (std::thread& t : threads) t.join();
  done.store(true);
  scraper.join();
  EXPECT_EQ(mismatches.load(), 0);
  // Every step of every thread's sessions counted once, none lost to a
  // race between the threads' observers.
  size_t steps = 0;
  for (const Episode& e : SampleEpisodes().episodes) steps += e.steps.size();
  EXPECT_EQ(CounterValue(metrics, "wentwrong_observations_total"),
            static_cast<double>(kThreads * steps));
}

TEST(ConcurrencyTest, ReloadsDoNotDisturbSessionsStartingAndRunning) {
  const fs::path root = fs::temp_directory_path() /
                        ("ww_concurrency_test_" + std::to_string(::getpid()));
  fs::remove_all(root);
  fs::create_directories(root);
  fs::copy(testing::TestModelRoot() / "default", root / "default",
           fs::copy_options::recursive);
  ModelRegistryOptions options;
  options.root = root;
  ModelRegistry registry(options);
  ASSERT_TRUE(registry.Reload().ok());

  const std::vector<v1::IdentifyRequest> requests = SampleRequests();
  std::atomic<int> failures{0};
  std::atomic<bool> done{false};
  std::thread reloader([&] {
    for (int i = 0; i < 3; ++i) {
      absl::StatusOr<model::VersionWriter> w =
          model::VersionWriter::Begin(root, "default");
      if (!w.ok()) {
        ++failures;
        continue;
      }
      for (const v1::ModelBundle& b : TestModels()->set.bundles) {
        if (!w->Add(b).ok()) ++failures;
      }
      if (!w->Commit().ok() || !registry.Reload().ok()) ++failures;
    }
    done.store(true);
  });
  std::vector<std::thread> sessions;
  for (int i = 0; i < kThreads - 1; ++i) {
    sessions.emplace_back([&] {
      size_t j = 0;
      do {
        absl::StatusOr<std::shared_ptr<const ServingModelSet>> set =
            registry.Find("");
        if (!set.ok() || registry.List().empty()) {
          ++failures;
          continue;
        }
        if (!RunIdentify(requests[j++ % requests.size()], *set,
                         SessionOptions{})
                 .ok()) {
          ++failures;
        }
      } while (!done.load());
    });
  }
  reloader.join();
  for (std::thread& t : sessions) t.join();
  EXPECT_EQ(failures.load(), 0);
  EXPECT_EQ(registry.reloads(), 4u);
  fs::remove_all(root);
}

}  // namespace
}  // namespace wentwrong::service
