#include "engine/eval/split.h"

#include <algorithm>
#include <map>
#include <set>

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace wentwrong::eval {
namespace {

// 120 episodes like the paper's: 49 DIS, 39 towers (UNB or SAFE), 32 LOC.
std::vector<std::string> PaperCauses() {
  std::vector<std::string> causes(120);
  std::fill(causes.begin(), causes.begin() + 49, "DIS");
  std::fill(causes.begin() + 49, causes.begin() + 73, "UNB");
  std::fill(causes.begin() + 73, causes.begin() + 88, "SAFE");
  std::fill(causes.begin() + 88, causes.end(), "LOC");
  return causes;
}

TEST(SplitMix64Test, KnownSequenceAndBounds) {
  // SplitMix64 from seed 0: the published first output.
  SplitMix64 rng(0);
  EXPECT_EQ(rng.Next(), 0xE220A8397B1DCDAFull);
  SplitMix64 r(5);
  for (int i = 0; i < 1000; ++i) EXPECT_LT(r.Below(7), 7u);
}

TEST(MakeSplitsTest, PartitionsEveryEpisode) {
  const std::vector<std::string> causes = PaperCauses();
  absl::StatusOr<std::vector<Split>> splits = MakeSplits(causes, {});
  ASSERT_TRUE(splits.ok()) << splits.status();
  ASSERT_EQ(splits->size(), 10u);
  for (const Split& s : *splits) {
    std::vector<int> all = s.train;
    all.insert(all.end(), s.test.begin(), s.test.end());
    std::sort(all.begin(), all.end());
    ASSERT_EQ(all.size(), causes.size());
    for (int i = 0; i < 120; ++i) EXPECT_EQ(all[i], i);
    EXPECT_TRUE(std::is_sorted(s.train.begin(), s.train.end()));
    EXPECT_NEAR(static_cast<double>(s.train.size()), 96, 2);
  }
}

TEST(MakeSplitsTest, DeterministicForASeedAndDifferentAcrossSeeds) {
  const std::vector<std::string> causes = PaperCauses();
  SplitOptions a;
  a.seed = 3;
  absl::StatusOr<std::vector<Split>> x = MakeSplits(causes, a);
  absl::StatusOr<std::vector<Split>> y = MakeSplits(causes, a);
  ASSERT_TRUE(x.ok() && y.ok());
  for (size_t k = 0; k < x->size(); ++k) {
    EXPECT_EQ((*x)[k].train, (*y)[k].train);
    EXPECT_EQ((*x)[k].test, (*y)[k].test);
  }
  EXPECT_NE((*x)[0].test, (*x)[1].test);  // splits differ from each other
  SplitOptions b = a;
  b.seed = 4;
  absl::StatusOr<std::vector<Split>> z = MakeSplits(causes, b);
  ASSERT_TRUE(z.ok());
  EXPECT_NE((*x)[0].test, (*z)[0].test);
  // Split k does not depend on how many splits are asked for.
  SplitOptions fewer = a;
  fewer.splits = 2;
  absl::StatusOr<std::vector<Split>> w = MakeSplits(causes, fewer);
  ASSERT_TRUE(w.ok());
  EXPECT_EQ((*w)[1].test, (*x)[1].test);
}

TEST(MakeSplitsTest, StratifiedSplitsKeepEveryCauseOnBothSides) {
  const std::vector<std::string> causes = PaperCauses();
  std::map<std::string, int> total;
  for (const std::string& c : causes) ++total[c];
  absl::StatusOr<std::vector<Split>> splits = MakeSplits(causes, {});
  ASSERT_TRUE(splits.ok());
  for (const Split& s : *splits) {
    std::map<std::string, int> train;
    for (int i : s.train) ++train[causes[i]];
    for (const auto& [cause, n] : total) {
      EXPECT_EQ(train[cause], static_cast<int>(std::lround(0.8 * n))) << cause;
    }
  }
  // A rare cause still appears in training and in test.
  std::vector<std::string> rare(20, "LOC");
  rare[3] = "UNB";
  rare[11] = "UNB";
  absl::StatusOr<std::vector<Split>> r = MakeSplits(rare, {});
  ASSERT_TRUE(r.ok());
  for (const Split& s : *r) {
    const auto in_train = std::count(s.train.begin(), s.train.end(), 3) +
                          std::count(s.train.begin(), s.train.end(), 11);
    EXPECT_EQ(in_train, 1);
  }
}

TEST(MakeSplitsTest, UnstratifiedSplitsShuffleEverything) {
  SplitOptions o;
  o.stratify = false;
  o.train_fraction = 0.5;
  absl::StatusOr<std::vector<Split>> s = MakeSplits(PaperCauses(), o);
  ASSERT_TRUE(s.ok());
  EXPECT_EQ((*s)[0].train.size(), 60u);
}

TEST(MakeSplitsTest, BadOptionsAreRefused) {
  const std::vector<std::string> causes = PaperCauses();
  SplitOptions o;
  o.train_fraction = 1.0;
  EXPECT_FALSE(MakeSplits(causes, o).ok());
  o.train_fraction = 0;
  EXPECT_FALSE(MakeSplits(causes, o).ok());
  o = {};
  o.splits = 0;
  EXPECT_FALSE(MakeSplits(causes, o).ok());
  EXPECT_FALSE(MakeSplits({"LOC"}, {}).ok());
}

}  // namespace
}  // namespace wentwrong::eval
