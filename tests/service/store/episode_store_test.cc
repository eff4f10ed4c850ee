// The episode store on both back ends, each a real database: an SQLite
// file in a fresh folder and a PostgreSQL server started for the program.
#include "service/store/episode_store.h"

#include <sqlite3.h>

#include <filesystem>
#include <fstream>

#include "absl/strings/match.h"
#include "gtest/gtest.h"
#include "service/store/feedback.h"
#include "tests/engine/data/test_episodes.h"
#include "tests/service/store/store_test_util.h"

namespace wentwrong::store {
namespace {

using ::wentwrong::testing::FreshStoreUrl;
using ::wentwrong::testing::MakeRecord;

class EpisodeStoreTest : public ::testing::TestWithParam<std::string> {
 protected:
  void SetUp() override {
    url_ = FreshStoreUrl(GetParam());
    absl::StatusOr<std::unique_ptr<EpisodeStore>> store =
        OpenEpisodeStore(url_);
    ASSERT_TRUE(store.ok()) << store.status();
    store_ = *std::move(store);
  }

  v1::Feedback Label(const std::string& cause, double onset,
                     const std::string& who = "operator") {
    v1::Feedback f;
    f.set_cause(cause);
    f.set_onset_seconds(onset);
    f.set_note("seen on camera");
    f.set_principal(who);
    f.set_at_us(42);
    return f;
  }

  std::string url_;
  std::unique_ptr<EpisodeStore> store_;
};

TEST_P(EpisodeStoreTest, PutThenGetGivesTheWholeRecord) {
  EXPECT_EQ(store_->kind(), GetParam());
  const v1::EpisodeRecord record = MakeRecord("ep-1", 30, "DIS");
  absl::StatusOr<int64_t> id = store_->Put(record);
  ASSERT_TRUE(id.ok()) << id.status();
  absl::StatusOr<StoredEpisode> got = store_->Get("ep-1");
  ASSERT_TRUE(got.ok()) << got.status();
  EXPECT_EQ(got->entry.record_id(), *id);
  EXPECT_EQ(got->entry.robot_id(), "r1");
  EXPECT_EQ(got->entry.site(), "lab");
  EXPECT_EQ(got->entry.cause(), "DIS");
  EXPECT_EQ(got->entry.steps(), 30u);
  EXPECT_NEAR(got->entry.duration_seconds(), 2.9, 1e-9);
  EXPECT_EQ(got->entry.ending(), v1::RecordedEnding::KIND_COMPLETED);
  EXPECT_FALSE(got->entry.has_label());
  v1::EpisodeRecord expected = record;
  expected.set_record_id(*id);
  EXPECT_EQ(got->record.SerializeAsString(), expected.SerializeAsString());
  EXPECT_TRUE(got->feedback.empty());
}

TEST_P(EpisodeStoreTest, AnEpisodeIdGivesItsLatestRecordingAndHashIdsAny) {
  absl::StatusOr<int64_t> first = store_->Put(MakeRecord("ep", 5, "LOC"));
  absl::StatusOr<int64_t> second = store_->Put(MakeRecord("ep", 7, "UNB"));
  ASSERT_TRUE(first.ok() && second.ok());
  EXPECT_GT(*second, *first);
  absl::StatusOr<StoredEpisode> latest = store_->Get("ep");
  ASSERT_TRUE(latest.ok()) << latest.status();
  EXPECT_EQ(latest->entry.record_id(), *second);
  EXPECT_EQ(latest->entry.cause(), "UNB");
  absl::StatusOr<StoredEpisode> older =
      store_->Get("#" + std::to_string(*first));
  ASSERT_TRUE(older.ok()) << older.status();
  EXPECT_EQ(older->entry.cause(), "LOC");
  EXPECT_TRUE(absl::IsNotFound(store_->Get("nope").status()));
  EXPECT_TRUE(absl::IsNotFound(store_->Get("#999999").status()));
  EXPECT_TRUE(absl::IsInvalidArgument(store_->Get("#x").status()));
}

TEST_P(EpisodeStoreTest, FeedbackIsKeptInOrderAndTheLatestLabels) {
  absl::StatusOr<int64_t> id = store_->Put(MakeRecord("ep", 20, "UNKNOWN"));
  ASSERT_TRUE(id.ok());
  ASSERT_TRUE(store_->AddFeedback(*id, Label("DIS", 1.0, "alice")).ok());
  ASSERT_TRUE(store_->AddFeedback(*id, Label("SLIP", 1.2, "bob")).ok());
  absl::StatusOr<StoredEpisode> got = store_->Get("ep");
  ASSERT_TRUE(got.ok());
  ASSERT_EQ(got->feedback.size(), 2u);
  EXPECT_EQ(got->feedback[0].principal(), "alice");
  EXPECT_EQ(got->feedback[1].cause(), "SLIP");
  ASSERT_TRUE(got->entry.has_label());
  EXPECT_EQ(got->entry.label().cause(), "SLIP");
  EXPECT_EQ(got->entry.label().principal(), "bob");
  EXPECT_DOUBLE_EQ(got->entry.label().onset_seconds(), 1.2);
  EXPECT_EQ(got->entry.feedback_count(), 2u);
  EXPECT_TRUE(
      absl::IsNotFound(store_->AddFeedback(*id + 100, Label("DIS", 1))));
}

TEST_P(EpisodeStoreTest, ListFiltersAndPages) {
  ASSERT_TRUE(store_->Put(MakeRecord("a", 5, "LOC", "r1", "lab")).ok());
  absl::StatusOr<int64_t> b =
      store_->Put(MakeRecord("b", 5, "DIS", "r2", "lab"));
  ASSERT_TRUE(store_->Put(MakeRecord("c", 5, "DIS", "r2", "plant")).ok());
  ASSERT_TRUE(b.ok());
  ASSERT_TRUE(store_->AddFeedback(*b, Label("UNB", 0.2)).ok());

  HistoryQuery all;
  absl::StatusOr<HistoryPage> page = store_->List(all);
  ASSERT_TRUE(page.ok()) << page.status();
  ASSERT_EQ(page->entries.size(), 3u);
  EXPECT_EQ(page->entries[0].episode_id(), "c");  // newest first
  EXPECT_EQ(page->next_before_record_id, 0);

  HistoryQuery robot;
  robot.robot_id = "r2";
  EXPECT_EQ(store_->List(robot)->entries.size(), 2u);
  HistoryQuery site;
  site.site = "plant";
  EXPECT_EQ(store_->List(site)->entries.size(), 1u);
  // The cause is the label's when labelled: b is UNB now, not DIS.
  HistoryQuery cause;
  cause.cause = "DIS";
  ASSERT_EQ(store_->List(cause)->entries.size(), 1u);
  EXPECT_EQ(store_->List(cause)->entries[0].episode_id(), "c");
  cause.cause = "UNB";
  EXPECT_EQ(store_->List(cause)->entries.size(), 1u);
  HistoryQuery labelled;
  labelled.labelled = true;
  ASSERT_EQ(store_->List(labelled)->entries.size(), 1u);
  EXPECT_EQ(store_->List(labelled)->entries[0].label().cause(), "UNB");
  labelled.labelled = false;
  EXPECT_EQ(store_->List(labelled)->entries.size(), 2u);
  HistoryQuery future;
  future.since_us = INT64_MAX / 2;
  EXPECT_TRUE(store_->List(future)->entries.empty());
  HistoryQuery past;
  past.until_us = 1;
  EXPECT_TRUE(store_->List(past)->entries.empty());

  HistoryQuery paged;
  paged.page_size = 2;
  absl::StatusOr<HistoryPage> first = store_->List(paged);
  ASSERT_TRUE(first.ok());
  ASSERT_EQ(first->entries.size(), 2u);
  ASSERT_NE(first->next_before_record_id, 0);
  paged.before_record_id = first->next_before_record_id;
  absl::StatusOr<HistoryPage> second = store_->List(paged);
  ASSERT_EQ(second->entries.size(), 1u);
  EXPECT_EQ(second->entries[0].episode_id(), "a");
  EXPECT_EQ(second->next_before_record_id, 0);

  HistoryQuery huge;
  huge.page_size = kMaxPageSize + 1;
  EXPECT_TRUE(absl::IsInvalidArgument(store_->List(huge).status()));
}

TEST_P(EpisodeStoreTest, RetentionDeletesOldEpisodesAndTheirFeedback) {
  v1::EpisodeRecord old = MakeRecord("old", 3, "LOC");
  old.set_started_at_us(1000);
  old.set_ended_at_us(2000);
  absl::StatusOr<int64_t> id = store_->Put(old);
  ASSERT_TRUE(id.ok());
  ASSERT_TRUE(store_->AddFeedback(*id, Label("LOC", 0.1)).ok());
  ASSERT_TRUE(store_->Put(MakeRecord("new", 3, "LOC")).ok());
  absl::StatusOr<int64_t> deleted = store_->DeleteEndedBefore(3000);
  ASSERT_TRUE(deleted.ok()) << deleted.status();
  EXPECT_EQ(*deleted, 1);
  EXPECT_TRUE(absl::IsNotFound(store_->Get("old").status()));
  EXPECT_TRUE(store_->Get("new").ok());
}

TEST_P(EpisodeStoreTest, ReopeningKeepsTheDataAndTheSchema) {
  ASSERT_TRUE(store_->Put(MakeRecord("kept", 3, "LOC")).ok());
  store_.reset();
  absl::StatusOr<std::unique_ptr<EpisodeStore>> again = OpenEpisodeStore(url_);
  ASSERT_TRUE(again.ok()) << again.status();
  EXPECT_EQ(*(*again)->SchemaVersion(), kSchemaVersion);
  EXPECT_TRUE((*again)->Get("kept").ok());
}

INSTANTIATE_TEST_SUITE_P(Backends, EpisodeStoreTest,
                         ::testing::Values("sqlite", "postgresql"),
                         [](const auto& info) { return info.param; });

// A store of a newer schema than this build knows is refused, naming both.
TEST(EpisodeStoreSchemaTest, NewerSqliteSchemaIsRefused) {
  const std::string url = FreshStoreUrl("sqlite");
  ASSERT_TRUE(OpenEpisodeStore(url).ok());
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(url.substr(7).c_str(), &db), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(db, "UPDATE wentwrong_schema SET version = 99",
                         nullptr, nullptr, nullptr),
            SQLITE_OK);
  sqlite3_close(db);
  absl::StatusOr<std::unique_ptr<EpisodeStore>> store = OpenEpisodeStore(url);
  ASSERT_TRUE(absl::IsFailedPrecondition(store.status())) << store.status();
  EXPECT_TRUE(absl::StrContains(store.status().message(), "version 99"));
  EXPECT_TRUE(absl::StrContains(store.status().message(), "build's 1"));
}

TEST(EpisodeStoreSchemaTest, NewerPostgresSchemaIsRefused) {
  const std::string url = FreshStoreUrl("postgresql");
  ASSERT_TRUE(OpenEpisodeStore(url).ok());
  const std::string db = url.substr(url.rfind('/') + 1);
  testing::PostgresServer* server = testing::SharedPostgres();
  ASSERT_NE(server, nullptr);
  ASSERT_TRUE(server->Psql("UPDATE wentwrong_schema SET version = 7", db).ok());
  absl::StatusOr<std::unique_ptr<EpisodeStore>> store = OpenEpisodeStore(url);
  ASSERT_TRUE(absl::IsFailedPrecondition(store.status())) << store.status();
  EXPECT_TRUE(absl::StrContains(store.status().message(), "version 7"));
}

TEST(EpisodeStoreFaultTest, AFileThatIsNotADatabaseIsUnavailable) {
  const std::filesystem::path dir = testing::FreshDir();
  std::filesystem::create_directories(dir);
  testing::WriteText(dir / "episodes.db",
                     std::string(8192, 'x') + " this is no database");
  absl::StatusOr<std::unique_ptr<EpisodeStore>> store =
      OpenEpisodeStore("sqlite:" + (dir / "episodes.db").string());
  ASSERT_TRUE(absl::IsUnavailable(store.status())) << store.status();
  EXPECT_TRUE(absl::StrContains(store.status().message(), "not a database"))
      << store.status();
}

TEST(EpisodeStoreFaultTest, AReadOnlyFolderIsUnavailable) {
  // /proc refuses new files even to root (a chmod would not stop root).
  absl::StatusOr<std::unique_ptr<EpisodeStore>> store =
      OpenEpisodeStore("sqlite:/proc/wentwrong-store-test/episodes.db");
  ASSERT_TRUE(absl::IsUnavailable(store.status())) << store.status();
  EXPECT_TRUE(absl::StrContains(store.status().message(), "/proc/"));
}

TEST(EpisodeStoreFaultTest, APostgresThatIsNotThereIsUnavailable) {
  // Port 1 on loopback: nothing listens.
  absl::StatusOr<std::unique_ptr<EpisodeStore>> store =
      OpenEpisodeStore("postgresql://postgres:secret@127.0.0.1:1/none");
  ASSERT_TRUE(absl::IsUnavailable(store.status())) << store.status();
  EXPECT_FALSE(absl::StrContains(store.status().message(), "secret"));
}

TEST(EpisodeStoreFaultTest, BadUrlsAreRefused) {
  for (const char* url : {"", "sqlite:", "mysql://x", "episodes.db"}) {
    EXPECT_TRUE(absl::IsInvalidArgument(OpenEpisodeStore(url).status())) << url;
  }
}

}  // namespace
}  // namespace wentwrong::store
