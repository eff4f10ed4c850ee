// EpisodeStore::Summarize on both back ends (an SQLite file and a real
// PostgreSQL server): counts per bucket and key, the worst robots, the
// totals, the filters and the bound on the counts answered.
#include <string>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "gtest/gtest.h"
#include "service/store/episode_store.h"
#include "tests/service/store/store_test_util.h"

namespace wentwrong::store {
namespace {

using ::wentwrong::testing::FreshStoreUrl;
using ::wentwrong::testing::MakeRecord;

constexpr int64_t kHour = 3'600'000'000;
constexpr int64_t kT0 = 1'790'000'000'000'000;  // a whole hour (us)

class SummaryTest : public ::testing::TestWithParam<std::string> {
 protected:
  void SetUp() override {
    absl::StatusOr<std::unique_ptr<EpisodeStore>> store =
        OpenEpisodeStore(FreshStoreUrl(GetParam()));
    ASSERT_TRUE(store.ok()) << store.status();
    store_ = *std::move(store);
  }

  // An episode of `robot` at `site` started `at` us after kT0.
  int64_t Put(int64_t at, const std::string& cause, const std::string& robot,
              const std::string& site = "lab") {
    v1::EpisodeRecord record = MakeRecord("ep", 10, cause, robot, site);
    if (cause == "UNKNOWN") {
      record.mutable_identifications(0)->mutable_identification()->set_unknown(
          true);
    }
    record.set_started_at_us(kT0 + at);
    record.set_ended_at_us(kT0 + at + 1'000'000);
    absl::StatusOr<int64_t> id = store_->Put(record);
    EXPECT_TRUE(id.ok()) << id.status();
    return id.value_or(0);
  }

  void Label(int64_t id, const std::string& cause) {
    v1::Feedback f;
    f.set_cause(cause);
    f.set_principal("operator");
    f.set_at_us(kT0);
    ASSERT_TRUE(store_->AddFeedback(id, f).ok());
  }

  SummaryQuery Day() const {
    SummaryQuery q;
    q.since_us = kT0;
    q.until_us = kT0 + 24 * kHour;
    q.bucket_us = kHour;
    q.safe_causes = {"SAFE"};
    return q;
  }

  std::unique_ptr<EpisodeStore> store_;
};

// Each count as "bucket:key=n".
std::vector<std::string> Counts(const v1::HistorySummaryResponse& s) {
  std::vector<std::string> out;
  for (const auto& c : s.counts()) {
    out.push_back(absl::StrCat((c.bucket_start_us() - kT0) / kHour, ":",
                               c.key(), "=", c.episodes()));
  }
  return out;
}

TEST_P(SummaryTest, CountsByBucketAndCauseTheLabelWinning) {
  Put(0, "DIS", "arm-1");
  Put(10, "DIS", "arm-2");
  const int64_t relabelled = Put(20, "LOC", "arm-2");
  Put(kHour + 5, "SAFE", "arm-1");
  Put(3 * kHour, "UNKNOWN", "arm-3", "plant");
  Put(-1, "DIS", "arm-1");          // before the range
  Put(24 * kHour, "DIS", "arm-1");  // at its end: after it
  Label(relabelled, "SLIP");

  absl::StatusOr<v1::HistorySummaryResponse> s = store_->Summarize(Day());
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_EQ(Counts(*s), (std::vector<std::string>{"0:DIS=2", "0:SLIP=1",
                                                  "1:SAFE=1", "3:UNKNOWN=1"}));
  EXPECT_FALSE(s->truncated());
  EXPECT_EQ(s->episodes(), 5u);
  EXPECT_EQ(s->anomalous(), 4u);  // DIS, DIS, LOC, UNKNOWN
  EXPECT_EQ(s->labelled(), 1u);
  EXPECT_EQ(s->corrected(), 1u);
  EXPECT_EQ(s->waiting(), 4u);
  EXPECT_EQ(s->bucket_seconds(), 3600u);

  SummaryQuery by_robot = Day();
  by_robot.by = v1::HistorySummaryRequest::BY_ROBOT;
  EXPECT_EQ(Counts(*store_->Summarize(by_robot)),
            (std::vector<std::string>{"0:arm-1=1", "0:arm-2=2", "1:arm-1=1",
                                      "3:arm-3=1"}));
  SummaryQuery by_site = Day();
  by_site.by = v1::HistorySummaryRequest::BY_SITE;
  by_site.site = "plant";
  EXPECT_EQ(Counts(*store_->Summarize(by_site)),
            (std::vector<std::string>{"3:plant=1"}));
  SummaryQuery one_robot = Day();
  one_robot.robot_id = "arm-1";
  EXPECT_EQ(Counts(*store_->Summarize(one_robot)),
            (std::vector<std::string>{"0:DIS=1", "1:SAFE=1"}));
}

TEST_P(SummaryTest, WorstRobotsMostAnomalousThenMostCorrected) {
  // arm-1: 1 anomalous of 3; arm-2: 2 anomalous, 1 corrected; arm-3: 2
  // anomalous, none corrected; arm-4: safe only.
  Put(0, "SAFE", "arm-1");
  Put(1, "SAFE", "arm-1");
  Put(2, "DIS", "arm-1");
  Put(3, "DIS", "arm-2");
  Label(Put(4, "UNKNOWN", "arm-2"), "SLIP");
  Put(5, "LOC", "arm-3");
  Label(Put(6, "LOC", "arm-3"), "LOC");  // confirmed: not corrected
  Put(7, "SAFE", "arm-4");

  SummaryQuery q = Day();
  q.robots = 3;
  absl::StatusOr<v1::HistorySummaryResponse> s = store_->Summarize(q);
  ASSERT_TRUE(s.ok()) << s.status();
  ASSERT_EQ(s->worst_robots_size(), 3);
  EXPECT_EQ(s->worst_robots(0).robot_id(), "arm-2");
  EXPECT_EQ(s->worst_robots(0).anomalous(), 2u);
  EXPECT_EQ(s->worst_robots(0).corrected(), 1u);
  EXPECT_EQ(s->worst_robots(0).waiting(), 1u);
  EXPECT_EQ(s->worst_robots(1).robot_id(), "arm-3");
  EXPECT_EQ(s->worst_robots(1).corrected(), 0u);
  EXPECT_EQ(s->worst_robots(2).robot_id(), "arm-1");
  EXPECT_EQ(s->worst_robots(2).episodes(), 3u);
  EXPECT_EQ(s->worst_robots(2).anomalous(), 1u);
  EXPECT_EQ(s->corrected(), 1u);
  EXPECT_EQ(s->labelled(), 2u);

  // Without safe causes every verdict is an anomaly.
  q.safe_causes.clear();
  q.robots = 10;
  EXPECT_EQ(store_->Summarize(q)->anomalous(), 8u);
}

TEST_P(SummaryTest, PastMaxCountsTheLatestBucketsAreLeftOutWhole) {
  Put(0, "DIS", "a");
  Put(1, "LOC", "a");
  Put(kHour, "DIS", "a");
  Put(kHour + 1, "LOC", "a");
  Put(kHour + 2, "UNB", "a");
  SummaryQuery q = Day();
  q.max_counts = 4;  // bucket 1's three keys do not fit beside bucket 0's
  absl::StatusOr<v1::HistorySummaryResponse> s = store_->Summarize(q);
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_TRUE(s->truncated());
  EXPECT_EQ(Counts(*s), (std::vector<std::string>{"0:DIS=1", "0:LOC=1"}));
  EXPECT_EQ(s->episodes(), 5u);  // the totals are whole
  q.max_counts = 5;
  EXPECT_FALSE(store_->Summarize(q)->truncated());
  EXPECT_EQ(store_->Summarize(q)->counts_size(), 5);
}

TEST_P(SummaryTest, AnEmptyStoreAndBadQueries) {
  absl::StatusOr<v1::HistorySummaryResponse> s = store_->Summarize(Day());
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_EQ(s->counts_size(), 0);
  EXPECT_EQ(s->worst_robots_size(), 0);
  EXPECT_EQ(s->episodes(), 0u);
  SummaryQuery empty = Day();
  empty.until_us = empty.since_us;
  EXPECT_TRUE(
      absl::StrContains(store_->Summarize(empty).status().message(), "since"));
  SummaryQuery bucket = Day();
  bucket.bucket_us = 0;
  EXPECT_TRUE(absl::StrContains(store_->Summarize(bucket).status().message(),
                                "bucket"));
  SummaryQuery robots = Day();
  robots.robots = 0;
  EXPECT_TRUE(absl::IsInvalidArgument(store_->Summarize(robots).status()));
}

INSTANTIATE_TEST_SUITE_P(Backends, SummaryTest,
                         ::testing::Values("sqlite", "postgresql"),
                         [](const auto& info) { return info.param; });

}  // namespace
}  // namespace wentwrong::store
