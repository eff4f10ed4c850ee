#include "engine/identify/vote.h"

#include <gtest/gtest.h>

namespace wentwrong {
namespace {

TEST(MajorityVoteTest, AllSafeIsSafeWithNoOnset) {
  const Vote vote = MajorityVote({0, 0, 0, 0}, 4);
  EXPECT_EQ(vote.cause, kSafeClass);
  EXPECT_EQ(vote.onset_step, -1);
  EXPECT_EQ(vote.votes, (std::vector<int>{4, 0, 0, 0}));
}

TEST(MajorityVoteTest, SafeStepsDoNotVote) {
  // Mostly safe, but the only anomaly with enough steps wins.
  const Vote vote = MajorityVote({0, 0, 0, 0, 0, 0, 2, 2, 2, 2}, 4);
  EXPECT_EQ(vote.cause, 2);
  EXPECT_EQ(vote.onset_step, 6);
}

TEST(MajorityVoteTest, TooFewAnomalyStepsIsSafe) {
  const Vote vote = MajorityVote({0, 1, 0, 0, 1, 0}, 4);
  EXPECT_EQ(vote.cause, kSafeClass);
  EXPECT_EQ(vote.onset_step, -1);
}

TEST(MajorityVoteTest, MostStepsWins) {
  const Vote vote = MajorityVote({1, 1, 3, 3, 3, 3, 1}, 4);
  EXPECT_EQ(vote.cause, 3);
  EXPECT_EQ(vote.votes[1], 3);
  EXPECT_EQ(vote.onset_step, 2);
}

TEST(MajorityVoteTest, TieGoesToEarlierSustainedRun) {
  // Class 2 appears first but only in isolated steps; class 1 runs first.
  const Vote vote = MajorityVote({2, 0, 1, 1, 1, 2, 0, 2, 0}, 3);
  EXPECT_EQ(vote.votes[1], 3);
  EXPECT_EQ(vote.votes[2], 3);
  EXPECT_EQ(vote.cause, 1);
  EXPECT_EQ(vote.onset_step, 2);
}

TEST(MajorityVoteTest, ExactTieGoesToLowerIndex) {
  const Vote vote =
      MajorityVote({1, 1, 1, 0, 2, 2, 2}, 3, {.sustained_run = 10});
  // Neither runs 10 steps: onsets are first steps 0 and 4; 1 is earlier.
  EXPECT_EQ(vote.cause, 1);
  EXPECT_EQ(vote.onset_step, 0);
}

TEST(MajorityVoteTest, OnsetSkipsIsolatedEarlySteps) {
  const Vote vote = MajorityVote({0, 1, 0, 0, 1, 1, 1, 1}, 2);
  EXPECT_EQ(vote.cause, 1);
  EXPECT_EQ(vote.onset_step, 4);
}

TEST(MajorityVoteTest, OutOfRangeLabelsAreIgnored) {
  const Vote vote = MajorityVote({-1, 7, 1, 1, 1}, 2);
  EXPECT_EQ(vote.cause, 1);
  EXPECT_EQ(vote.votes, (std::vector<int>{0, 3}));
}

TEST(MajorityVoteTest, EmptyLabelsAreSafe) {
  const Vote vote = MajorityVote({}, 4);
  EXPECT_EQ(vote.cause, kSafeClass);
  EXPECT_EQ(vote.votes.size(), 4u);
}

}  // namespace
}  // namespace wentwrong
