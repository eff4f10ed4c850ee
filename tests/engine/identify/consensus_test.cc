// The weighted consensus: the documented formula on planted cases.
#include "engine/identify/consensus.h"

#include <cmath>

#include "gtest/gtest.h"

namespace wentwrong {
namespace {

TEST(ConsensusTest, WeightIsTheLaplaceSmoothedLogOdds) {
  // 8 of 10 right, 5 classes: p = 9/12, w = ln(0.75 * 4 / 0.25) = ln 12.
  EXPECT_DOUBLE_EQ(ConsensusWeight(8, 10, 5), std::log(12.0));
  // No better than guessing among 4 classes: p = (2+1)/(10+2) = 1/4.
  EXPECT_DOUBLE_EQ(ConsensusWeight(2, 10, 4), 0.0);
  EXPECT_DOUBLE_EQ(ConsensusWeight(0, 10, 4), 0.0);  // worse: clipped
  EXPECT_DOUBLE_EQ(ConsensusWeight(0, 0, 4), 1.0);   // not validated
  EXPECT_DOUBLE_EQ(ConsensusWeight(10, 10, 2), std::log(11.0));
}

TEST(ConsensusTest, OneStrongEngineOutweighsTwoWeakOnes) {
  // Engine 0 was right on 19 of 20 validation episodes, engines 1 and 2 on
  // 8 of 20 (4 classes): ln(20/22*3/(2/22)) = ln 30 against 2 ln(9/13*3)
  // = 2 ln(27/13), i.e. 3.40 against 1.46.
  const std::vector<double> w = {ConsensusWeight(19, 20, 4),
                                 ConsensusWeight(8, 20, 4),
                                 ConsensusWeight(8, 20, 4)};
  EXPECT_NEAR(w[0], std::log(30.0), 1e-12);
  EXPECT_NEAR(w[1], std::log(27.0 / 13.0), 1e-12);
  EXPECT_EQ(ConsensusCause({2, 3, 3}, w, 4), 2);
  // The plain majority stays an option.
  EXPECT_EQ(ConsensusCause({2, 3, 3}, w, 4, {.weighted = false}), 3);
}

TEST(ConsensusTest, TiesGoToTheHeaviestEngineThenTheFirst) {
  EXPECT_EQ(ConsensusCause({1, 2}, {0.5, 0.5}, 3), 1);
  // 1.0 against 0.4 + 0.6: engine 0 is the heaviest of the tied.
  EXPECT_EQ(ConsensusCause({1, 2, 2}, {1.0, 0.4, 0.6}, 3), 1);
  EXPECT_EQ(ConsensusCause({1, 2}, {0.0, 0.0}, 3), 1);  // all 0: majority
  EXPECT_EQ(ConsensusCause({}, {}, 3), -1);
  EXPECT_EQ(ConsensusCause({1, 2, 2}, {}, 3), 2);  // no weights: majority
}

}  // namespace
}  // namespace wentwrong
