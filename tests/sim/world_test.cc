#include "sim/world.h"

#include "gtest/gtest.h"

namespace wentwrong::sim {
namespace {

constexpr double kHalf = 0.025;  // 5 cm blocks

StackLevel Block(double x, double y) { return {x, y, kHalf, kHalf, 0.06}; }

TEST(TowerStabilityTest, CentredTowerHolds) {
  EXPECT_EQ(
      LowestFailingLevel({Block(0.6, 0.1), Block(0.6, 0.1), Block(0.6, 0.1)}),
      -1);
}

TEST(TowerStabilityTest, SingleBlocksAndEmptyStacksHold) {
  EXPECT_EQ(LowestFailingLevel({}), -1);
  EXPECT_EQ(LowestFailingLevel({Block(0.0, 0.0)}), -1);
}

TEST(TowerStabilityTest, OffsetBeyondHalfWidthFalls) {
  EXPECT_EQ(LowestFailingLevel({Block(0.0, 0.0), Block(0.026, 0.0)}), 0);
  EXPECT_EQ(LowestFailingLevel({Block(0.0, 0.0), Block(0.0, -0.026)}), 0);
  // Within the half width on both axes it holds, even off centre.
  EXPECT_EQ(LowestFailingLevel({Block(0.0, 0.0), Block(0.024, -0.024)}), -1);
}

TEST(TowerStabilityTest, LoadAboveAnEarlierOffsetTipsTheBase) {
  // Each block is within half a width of the one below, but the centre of
  // mass of the top two (0.02 + 0.04) / 2 = 0.03 overhangs the base.
  const std::vector<StackLevel> tower = {Block(0.0, 0.0), Block(0.02, 0.0),
                                         Block(0.04, 0.0)};
  EXPECT_EQ(LowestFailingLevel({tower[0], tower[1]}), -1);
  EXPECT_EQ(LowestFailingLevel(tower), 0);
  // The same offsets in opposite directions balance.
  EXPECT_EQ(
      LowestFailingLevel({Block(0.0, 0.0), Block(0.02, 0.0), Block(0.0, 0.0)}),
      -1);
}

TEST(TowerStabilityTest, TopBlockOffTheMiddleBlockFailsAtTheMiddle) {
  EXPECT_EQ(LowestFailingLevel(
                {Block(0.0, 0.0), Block(-0.01, 0.0), Block(0.017, 0.0)}),
            1);
}

World TwoBlockStack() {
  World w;
  ObjectState a;
  a.spec = {"block_a", "block", {0.05, 0.05, 0.05}, 0.06};
  a.pos = {0.6, 0.0, 0.025};
  ObjectState b = a;
  b.spec.id = "block_b";
  b.pos = {0.61, 0.0, 0.075};
  b.on = "block_a";
  w.objects = {a, b};
  return w;
}

TEST(WorldTest, StackBelowFollowsOnToTheTable) {
  const World w = TwoBlockStack();
  EXPECT_EQ(StackBelow(w, 1), (std::vector<int>{0, 1}));
  EXPECT_EQ(StackBelow(w, 0), (std::vector<int>{0}));
  const std::vector<StackLevel> levels = StackLevels(w, {0, 1});
  ASSERT_EQ(levels.size(), 2u);
  EXPECT_DOUBLE_EQ(levels[1].x, 0.61);
  EXPECT_DOUBLE_EQ(levels[1].half_x, 0.025);
}

TEST(WorldTest, LaserSeesTheHighestSurfaceBelowTheGripper) {
  World w = TwoBlockStack();
  w.gripper = {0.61, 0.0, 0.30};
  EXPECT_NEAR(LaserDistance(w), 0.30 - 0.10, 1e-9);
  w.gripper = {0.40, 0.2, 0.30};  // over the bare table
  EXPECT_NEAR(LaserDistance(w), 0.30, 1e-9);
  w.objects[1].present = false;  // taken away
  w.gripper = {0.61, 0.0, 0.30};
  EXPECT_NEAR(LaserDistance(w), 0.30 - 0.05, 1e-9);
}

TEST(WorldTest, SurfaceBelowCountsOverlapWithMargins) {
  const World w = TwoBlockStack();
  double z = -1.0;
  // A point just past block_a's edge is over the table ...
  EXPECT_EQ(SurfaceBelow(w, 0.63, 0.0, 0.06, 1, &z), -1);
  EXPECT_EQ(z, 0.0);
  // ... but a block centred there overlaps block_a.
  EXPECT_EQ(SurfaceBelow(w, 0.63, 0.0, 0.06, 1, &z, 0.025, 0.025), 0);
  EXPECT_DOUBLE_EQ(z, 0.05);
}

TEST(WorldTest, TallObjectsHideWhatIsBehindThem) {
  World w;
  ObjectState block;
  block.spec = {"block_a", "block", {0.05, 0.05, 0.05}, 0.06};
  block.pos = {0.75, 0.0, 0.025};
  ObjectState pasta;
  pasta.spec = {"pasta_box", "pasta_box", {0.19, 0.06, 0.23}, 0.5};
  pasta.pos = {0.62, 0.0, 0.115};  // between the camera and the block
  w.objects = {block, pasta};
  const WorldOptions options;
  EXPECT_TRUE(HiddenBehind(w, options, 0));
  EXPECT_FALSE(HiddenBehind(w, options, 1));
  w.objects[1].pos.y = 0.25;  // moved aside
  EXPECT_FALSE(HiddenBehind(w, options, 0));
  // A block under another still shows its front face.
  w.objects[1] = block;
  w.objects[1].spec.id = "block_b";
  w.objects[1].pos.z = 0.075;
  EXPECT_FALSE(HiddenBehind(w, options, 0));
}

}  // namespace
}  // namespace wentwrong::sim
