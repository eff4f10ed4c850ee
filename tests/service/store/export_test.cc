// Recorded episodes as a data set folder: labels from the latest feedback
// (cause from its onset on), served verdicts for unlabelled episodes, new
// causes as new classes, what cannot be exported left out with a reason,
// and the folder read back by engine/data.
#include "service/store/export.h"

#include "absl/strings/match.h"
#include "gtest/gtest.h"
#include "tests/engine/data/test_episodes.h"
#include "tests/service/store/store_test_util.h"

namespace wentwrong::store {
namespace {

using ::wentwrong::testing::FreshStoreUrl;
using ::wentwrong::testing::MakeRecord;

v1::Feedback Label(const std::string& cause, std::optional<double> onset) {
  v1::Feedback f;
  f.set_cause(cause);
  if (onset.has_value()) f.set_onset_seconds(*onset);
  f.set_principal("operator");
  return f;
}

TEST(ExportTest, LabelsComeFromTheLatestFeedbackOrTheVerdict) {
  absl::StatusOr<std::unique_ptr<EpisodeStore>> store =
      OpenEpisodeStore(FreshStoreUrl("sqlite"));
  ASSERT_TRUE(store.ok()) << store.status();
  EpisodeStore& s = **store;
  const int64_t slipped = *s.Put(MakeRecord("slip one", 20, "UNKNOWN"));
  ASSERT_TRUE(s.AddFeedback(slipped, Label("DIS", 0.5)).ok());
  ASSERT_TRUE(s.AddFeedback(slipped, Label("SLIP", 1.0)).ok());  // wins
  ASSERT_TRUE(s.Put(MakeRecord("served", 10, "LOC")).ok());
  ASSERT_TRUE(s.Put(MakeRecord("unknown", 10, "UNKNOWN")).ok());
  v1::EpisodeRecord cut = MakeRecord("cut", 10, "LOC");
  cut.set_truncated(true);
  ASSERT_TRUE(s.Put(cut).ok());

  absl::StatusOr<ExportResult> all = ExportEpisodes(s, ExportOptions());
  ASSERT_TRUE(all.ok()) << all.status();
  ASSERT_EQ(all->dataset.episodes.size(), 2u);
  EXPECT_EQ(all->skipped.size(), 2u);
  EXPECT_TRUE(absl::StrContains(all->skipped[0], "UNKNOWN"));
  EXPECT_TRUE(absl::StrContains(all->skipped[1], "truncated"));
  const v1::DatasetInfo& info = all->dataset.info;
  ASSERT_EQ(info.classes_size(), 5);
  EXPECT_EQ(info.classes(4), "SLIP");

  const Episode& first = all->dataset.episodes[0];
  EXPECT_EQ(first.info.id(), "slip_one-r" + std::to_string(slipped));
  EXPECT_EQ(first.info.cause(), "SLIP");
  EXPECT_EQ(first.info.onset_step(), 10);  // the first step at 1.0 s
  EXPECT_EQ(first.steps[9].label(), "SAFE");
  EXPECT_EQ(first.steps[10].label(), "SLIP");
  EXPECT_TRUE(absl::StrContains(first.info.note(), "labelled by operator"));
  EXPECT_TRUE(all->labelled[0]);
  const Episode& second = all->dataset.episodes[1];
  EXPECT_EQ(second.info.cause(), "LOC");
  // No onset given: the first step detected (MakeRecord: half way).
  EXPECT_EQ(second.info.onset_step(), 5);
  EXPECT_FALSE(all->labelled[1]);

  ExportOptions labelled;
  labelled.labelled_only = true;
  absl::StatusOr<ExportResult> only = ExportEpisodes(s, labelled);
  ASSERT_TRUE(only.ok());
  EXPECT_EQ(only->dataset.episodes.size(), 1u);

  const std::filesystem::path dir = testing::FreshDir() / "fleet";
  ASSERT_TRUE(WriteExport(*all, dir.string()).ok());
  absl::StatusOr<Dataset> read = ReadDataset(dir);
  ASSERT_TRUE(read.ok()) << read.status();
  EXPECT_EQ(read->episodes.size(), 2u);
  EXPECT_EQ(read->episodes[0].steps[10].label(), "SLIP");
}

TEST(ExportTest, TheSafeClassHasNoOnsetAndLabelsEveryStepSafe) {
  absl::StatusOr<std::unique_ptr<EpisodeStore>> store =
      OpenEpisodeStore(FreshStoreUrl("sqlite"));
  ASSERT_TRUE(store.ok());
  const int64_t id = *(*store)->Put(MakeRecord("false alarm", 10, "DIS"));
  ASSERT_TRUE((*store)->AddFeedback(id, Label("SAFE", std::nullopt)).ok());
  absl::StatusOr<ExportResult> result =
      ExportEpisodes(**store, ExportOptions());
  ASSERT_TRUE(result.ok());
  const Episode& e = result->dataset.episodes.at(0);
  EXPECT_EQ(e.info.cause(), "SAFE");
  EXPECT_FALSE(e.info.has_onset_step());
  for (const v1::EpisodeStep& step : e.steps) EXPECT_EQ(step.label(), "SAFE");
}

}  // namespace
}  // namespace wentwrong::store
