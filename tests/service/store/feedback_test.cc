// What feedback an episode takes (ValidateFeedback) and how it labels the
// episode's steps (LabelSteps).
#include "service/store/feedback.h"

#include <cmath>
#include <optional>

#include "absl/strings/match.h"
#include "gtest/gtest.h"
#include "tests/service/store/store_test_util.h"

namespace wentwrong::store {
namespace {

using ::wentwrong::testing::MakeRecord;

StoredEpisode Episode(int steps) {
  StoredEpisode e;
  e.record = MakeRecord("ep", steps, "UNKNOWN");
  e.entry = SummarizeRecord(e.record);
  return e;
}

v1::Feedback Said(const std::string& cause, std::optional<double> onset = {},
                  const std::string& note = "") {
  v1::Feedback f;
  f.set_cause(cause);
  if (onset.has_value()) f.set_onset_seconds(*onset);
  f.set_note(note);
  return f;
}

std::string Error(const StoredEpisode& e, const v1::Feedback& f) {
  const absl::Status s = ValidateFeedback(e, f);
  EXPECT_TRUE(absl::IsInvalidArgument(s)) << s;
  return std::string(s.message());
}

TEST(FeedbackTest, KnownClassesAndNewCauseNamesAreTaken) {
  const StoredEpisode e = Episode(20);  // 0 .. 1.9 s
  EXPECT_TRUE(ValidateFeedback(e, Said("DIS", 1.0)).ok());
  EXPECT_TRUE(ValidateFeedback(e, Said("SLIP_WHILE_CARRIED", 0)).ok());
  EXPECT_TRUE(ValidateFeedback(e, Said("LOC", 1.9, "seen on camera")).ok());
  EXPECT_TRUE(ValidateFeedback(e, Said("SAFE")).ok());
}

TEST(FeedbackTest, BadFeedbackIsRefusedNamingTheField) {
  const StoredEpisode e = Episode(20);
  EXPECT_TRUE(absl::StrContains(Error(e, Said("")), "cause"));
  EXPECT_TRUE(absl::StrContains(Error(e, Said("slip")), "cause \"slip\""));
  EXPECT_TRUE(absl::StrContains(Error(e, Said("9LIVES")), "cause"));
  EXPECT_TRUE(absl::StrContains(Error(e, Said(std::string(33, 'A'))), "cause"));
  EXPECT_TRUE(absl::StrContains(Error(e, Said("UNKNOWN")), "no cause"));
  EXPECT_TRUE(
      absl::StrContains(Error(e, Said("DIS", 2.5)), "onset_seconds 2.5"));
  EXPECT_TRUE(absl::StrContains(Error(e, Said("DIS", -0.1)), "onset_seconds"));
  EXPECT_TRUE(
      absl::StrContains(Error(e, Said("DIS", std::nan(""))), "onset_seconds"));
  EXPECT_TRUE(absl::StrContains(Error(e, Said("SAFE", 1.0)), "no onset"));
  EXPECT_TRUE(absl::StrContains(
      Error(e, Said("DIS", 1.0, std::string(kMaxFeedbackNoteBytes + 1, 'n'))),
      "note"));
  EXPECT_TRUE(
      absl::StrContains(Error(e, Said("DIS", 1.0, "\xff\xfe")), "UTF-8"));
}

TEST(FeedbackTest, LabelsStartAtTheOnset) {
  const v1::EpisodeRecord record = MakeRecord("ep", 20, "UNKNOWN");
  EXPECT_EQ(LabelSteps(record, Said("DIS", 1.05)).onset_step, 11u);
  EXPECT_EQ(LabelSteps(record, Said("DIS", 0)).onset_step, 0u);
  // No onset: the first step detected (MakeRecord: from step 10).
  EXPECT_EQ(LabelSteps(record, Said("DIS")).onset_step, 10u);
  // The safe class labels every step safe.
  EXPECT_EQ(LabelSteps(record, Said("SAFE")).onset_step, 20u);
}

}  // namespace
}  // namespace wentwrong::store
