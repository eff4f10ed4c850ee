// The recorder's queue and writer thread on real stores: every episode
// written, the queue bounded in episodes and bytes with what does not fit
// counted, a PostgreSQL server stopped under it and started again (the
// waiting episodes are written when it returns), a store down at start,
// and what is left at a stop counted as not recorded.
#include "service/store/recorder.h"

#include <filesystem>
#include <fstream>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_format.h"
#include "gtest/gtest.h"
#include "prometheus/text_serializer.h"
#include "tests/service/store/store_test_util.h"

namespace wentwrong::store {
namespace {

using ::wentwrong::testing::FreshStoreUrl;
using ::wentwrong::testing::MakeRecord;
using ::wentwrong::testing::SharedPostgres;

struct Logged {
  std::mutex mu;
  std::vector<std::string> lines;
  bool Has(const std::string& part) {
    std::lock_guard<std::mutex> lock(mu);
    for (const std::string& line : lines) {
      if (absl::StrContains(line, part)) return true;
    }
    return false;
  }
};

RecorderOptions Options(const std::string& url, Logged* logged) {
  RecorderOptions options;
  options.url = url;
  options.retry_seconds = 0.05;
  options.log = [logged](const std::string& line) {
    std::lock_guard<std::mutex> lock(logged->mu);
    logged->lines.push_back(line);
  };
  return options;
}

std::string MetricsText(prometheus::Registry& registry) {
  return prometheus::TextSerializer().Serialize(registry.Collect());
}

size_t Stored(const std::string& url) {
  absl::StatusOr<std::unique_ptr<EpisodeStore>> store = OpenEpisodeStore(url);
  EXPECT_TRUE(store.ok()) << store.status();
  if (!store.ok()) return 0;
  HistoryQuery query;
  query.page_size = kMaxPageSize;
  absl::StatusOr<HistoryPage> page = (*store)->List(query);
  EXPECT_TRUE(page.ok()) << page.status();
  return page.ok() ? page->entries.size() : 0;
}

class RecorderTest : public ::testing::TestWithParam<std::string> {};

TEST_P(RecorderTest, WritesEveryEpisodeItIsHanded) {
  Logged logged;
  prometheus::Registry registry;
  const std::string url = FreshStoreUrl(GetParam());
  Recorder recorder(Options(url, &logged), registry);
  ASSERT_TRUE(recorder.Start().ok());
  for (int i = 0; i < 20; ++i) {
    recorder.Submit(MakeRecord("ep" + std::to_string(i), 10, "LOC"));
  }
  ASSERT_TRUE(recorder.Flush(60));
  EXPECT_EQ(recorder.counts().recorded, 20u);
  EXPECT_EQ(recorder.counts().dropped, 0u);
  EXPECT_EQ(Stored(url), 20u);
  const std::string metrics = MetricsText(registry);
  EXPECT_TRUE(absl::StrContains(metrics, "wentwrong_store_recorded_total 20"))
      << metrics;
  EXPECT_TRUE(
      absl::StrContains(metrics, "wentwrong_store_write_seconds_count 20"));
}

INSTANTIATE_TEST_SUITE_P(Backends, RecorderTest,
                         ::testing::Values("sqlite", "postgresql"),
                         [](const auto& info) { return info.param; });

TEST(RecorderFaultTest, AStoreDownFillsTheQueueAndCountsTheRestByName) {
  Logged logged;
  prometheus::Registry registry;
  // A file that is not a database: the store stays down.
  const std::string url = FreshStoreUrl("sqlite");
  const std::string path = url.substr(7);
  std::filesystem::create_directories(
      std::filesystem::path(path).parent_path());
  std::ofstream(path) << std::string(4096, 'z');
  RecorderOptions options = Options(url, &logged);
  options.queue_episodes = 3;
  Recorder recorder(options, registry);
  ASSERT_TRUE(recorder.Start().ok());  // serving goes on without the store
  EXPECT_TRUE(absl::IsUnavailable(recorder.store().status()));
  for (int i = 0; i < 5; ++i) {
    recorder.Submit(MakeRecord("ep" + std::to_string(i), 10, "LOC", "robot7"));
  }
  EXPECT_EQ(recorder.counts().queued, 3u);
  EXPECT_EQ(recorder.counts().dropped, 2u);
  EXPECT_TRUE(
      logged.Has("episode \"ep4\" of robot \"robot7\" not recorded "
                 "(queue_full)"));
  EXPECT_TRUE(logged.Has("not a database"));
  const std::string metrics = MetricsText(registry);
  EXPECT_TRUE(absl::StrContains(
      metrics, "wentwrong_store_dropped_total{reason=\"queue_full\"} 2"))
      << metrics;
  EXPECT_TRUE(absl::StrContains(metrics, "wentwrong_store_queue_depth 3"));
  EXPECT_TRUE(absl::StrContains(metrics, "wentwrong_store_up 0"));
  // At a stop, what still waits is counted too.
  recorder.Stop(0.1);
  EXPECT_EQ(recorder.counts().dropped, 5u);
  EXPECT_TRUE(absl::StrContains(
      MetricsText(registry),
      "wentwrong_store_dropped_total{reason=\"shutdown\"} 3"));
}

TEST(RecorderFaultTest, TheQueueIsBoundedInBytes) {
  Logged logged;
  prometheus::Registry registry;
  RecorderOptions options =
      Options("postgresql://postgres@127.0.0.1:1/none", &logged);
  const uint64_t one = MakeRecord("ep", 200, "LOC").ByteSizeLong();
  options.queue_bytes = one * 2 + one / 2;  // two fit, not three
  Recorder recorder(options, registry);
  ASSERT_TRUE(recorder.Start().ok());
  for (int i = 0; i < 4; ++i) recorder.Submit(MakeRecord("ep", 200, "LOC"));
  EXPECT_EQ(recorder.counts().queued, 2u);
  EXPECT_EQ(recorder.counts().dropped, 2u);
  EXPECT_TRUE(logged.Has("--store-queue-bytes"));
}

TEST(RecorderFaultTest, APostgresStoppedMidRunIsWrittenToWhenItReturns) {
  Logged logged;
  prometheus::Registry registry;
  const std::string url = FreshStoreUrl("postgresql");
  testing::PostgresServer* server = SharedPostgres();
  ASSERT_NE(server, nullptr);
  Recorder recorder(Options(url, &logged), registry);
  ASSERT_TRUE(recorder.Start().ok());
  recorder.Submit(MakeRecord("before", 10, "LOC"));
  ASSERT_TRUE(recorder.Flush(30));

  ASSERT_TRUE(server->Stop().ok());
  for (int i = 0; i < 3; ++i) {
    recorder.Submit(MakeRecord("during" + std::to_string(i), 10, "DIS"));
  }
  EXPECT_FALSE(recorder.Flush(0.5));  // nothing can be written now
  EXPECT_EQ(recorder.counts().queued, 3u);
  EXPECT_GT(recorder.counts().failures, 0u);
  EXPECT_TRUE(logged.Has("write failed") || logged.Has("not reachable"));

  ASSERT_TRUE(server->Start().ok());
  ASSERT_TRUE(recorder.Flush(60));
  EXPECT_EQ(recorder.counts().recorded, 4u);
  EXPECT_EQ(recorder.counts().dropped, 0u);
  EXPECT_EQ(Stored(url), 4u);
  EXPECT_TRUE(absl::StrContains(MetricsText(registry), "wentwrong_store_up 1"));
}

TEST(RecorderFaultTest, AStoreDownAtStartIsConnectedToLater) {
  Logged logged;
  prometheus::Registry registry;
  const std::string url = FreshStoreUrl("postgresql");
  testing::PostgresServer* server = SharedPostgres();
  ASSERT_NE(server, nullptr);
  ASSERT_TRUE(server->Stop().ok());
  Recorder recorder(Options(url, &logged), registry);
  ASSERT_TRUE(recorder.Start().ok());
  EXPECT_TRUE(absl::IsUnavailable(recorder.store().status()));
  EXPECT_TRUE(logged.Has("not reachable"));
  recorder.Submit(MakeRecord("waiting", 10, "UNB"));
  ASSERT_TRUE(server->Start().ok());
  ASSERT_TRUE(recorder.Flush(60));
  EXPECT_TRUE(recorder.store().ok());
  EXPECT_EQ(Stored(url), 1u);
}

TEST(RecorderFaultTest, ANewerSchemaStopsTheStart) {
  Logged logged;
  prometheus::Registry registry;
  const std::string url = FreshStoreUrl("postgresql");
  ASSERT_TRUE(OpenEpisodeStore(url).ok());
  const std::string db = url.substr(url.rfind('/') + 1);
  testing::PostgresServer* server = SharedPostgres();
  ASSERT_NE(server, nullptr);
  ASSERT_TRUE(server->Psql("UPDATE wentwrong_schema SET version = 2", db).ok());
  Recorder recorder(Options(url, &logged), registry);
  const absl::Status started = recorder.Start();
  EXPECT_TRUE(absl::IsFailedPrecondition(started)) << started;
}

}  // namespace
}  // namespace wentwrong::store
