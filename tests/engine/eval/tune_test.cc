// --tune never reads a test episode: the choice and every inner score on a
// split's training episodes are the same whatever the other episodes hold,
// while tuning with the other episodes included (peeking) scores
// differently.
#include "engine/eval/tune.h"

#include <numeric>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/engine/train/toy_dataset.h"

namespace wentwrong::eval {
namespace {

using ::testing::HasSubstr;

// Swaps UP and DOWN in the labels and causes of episodes [from, to): a test
// set on which what was learnt from the others is wrong.
void Poison(Dataset* d, const std::vector<int>& episodes) {
  for (int i : episodes) {
    Episode& e = d->episodes[i];
    auto swap = [](const std::string& l) -> std::string {
      return l == "UP" ? "DOWN" : l == "DOWN" ? "UP" : l;
    };
    e.info.set_cause(swap(e.info.cause()));
    for (v1::EpisodeStep& step : e.steps) step.set_label(swap(step.label()));
  }
}

TEST(TuneTest, TestEpisodesAreNeverRead) {
  const Dataset clean = testing::ToyDataset(8, 24);
  // Training: the first 5 episodes of every class; test: the other 3.
  std::vector<int> train, test;
  for (int i = 0; i < static_cast<int>(clean.episodes.size()); ++i) {
    (i % 8 < 5 ? train : test).push_back(i);
  }
  Dataset poisoned = clean;
  Poison(&poisoned, test);
  TuneOptions options;
  options.folds = 2;
  auto a = TuneEngine(clean, train, "forest", {}, options);
  auto b = TuneEngine(poisoned, train, "forest", {}, options);
  ASSERT_TRUE(a.ok()) << a.status();
  ASSERT_TRUE(b.ok()) << b.status();
  EXPECT_EQ(a->chosen, b->chosen);
  EXPECT_EQ(a->params, b->params);
  ASSERT_EQ(a->scores.size(), 4u);
  for (size_t g = 0; g < a->scores.size(); ++g) {
    EXPECT_EQ(a->scores[g].right, b->scores[g].right) << g;
    EXPECT_EQ(a->scores[g].total, b->scores[g].total) << g;
    EXPECT_EQ(a->scores[g].step_f1, b->scores[g].step_f1) << g;
  }
  // Peeking (the poisoned test episodes among the tuning episodes) changes
  // what tuning sees.
  std::vector<int> all(clean.episodes.size());
  std::iota(all.begin(), all.end(), 0);
  auto peeked = TuneEngine(poisoned, all, "forest", {}, options);
  ASSERT_TRUE(peeked.ok()) << peeked.status();
  bool differs = false;
  for (size_t g = 0; g < a->scores.size(); ++g) {
    differs |= peeked->scores[g].right * a->scores[g].total !=
               a->scores[g].right * peeked->scores[g].total;
  }
  EXPECT_TRUE(differs);
}

TEST(TuneTest, GridKeepsTheUsersParamsAndChoosesTheBest) {
  EXPECT_EQ(TuneGrid("forest").front(), ParamMap{});
  EXPECT_EQ(TuneGrid("nope"), std::vector<ParamMap>{ParamMap{}});
  // A fixed key overrides the grid's; points that become equal merge.
  const auto fixed = FixParams(TuneGrid("crf-lbfgs"), {{"c2", "3"}});
  EXPECT_EQ(fixed, (std::vector<ParamMap>{{{"c2", "3"}}}));
  EXPECT_EQ(FormatParams({{"b", "2"}, {"a", "1"}}), "a=1,b=2");
  EXPECT_EQ(FormatParams({}), "defaults");
  // 3/4 beats 2/3; equal fractions go to the higher step F, then the first.
  EXPECT_EQ(ChooseGridPoint({{2, 3, 0.9}, {3, 4, 0.1}}), 1);
  EXPECT_EQ(ChooseGridPoint({{2, 4, 0.5}, {1, 2, 0.6}}), 1);
  EXPECT_EQ(ChooseGridPoint({{2, 4, 0.5}, {1, 2, 0.5}}), 0);
  EXPECT_EQ(ChooseGridPoint({{0, 0, 0}, {1, 2, 0.5}}), 1);  // not run: skipped
  TuneOptions bad;
  bad.folds = 1;
  auto r = TuneEngine(testing::ToyDataset(), {0, 1}, "forest", {}, bad);
  EXPECT_THAT(std::string(r.status().message()), HasSubstr("2 inner folds"));
}

}  // namespace
}  // namespace wentwrong::eval
