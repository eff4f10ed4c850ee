#include "engine/identify/crf/crf_features.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <vector>

namespace wentwrong::crf {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;

LabelledSequence Sequence(std::vector<std::vector<float>> rows) {
  LabelledSequence s;
  s.id = "s";
  s.x.resize(static_cast<Eigen::Index>(rows.size()),
             static_cast<Eigen::Index>(rows[0].size()));
  for (size_t t = 0; t < rows.size(); ++t) {
    for (size_t j = 0; j < rows[t].size(); ++j) s.x(t, j) = rows[t][j];
  }
  s.y.assign(rows.size(), 0);
  return s;
}

TEST(AttributeMapTest, IndicatorsAndQuantileBins) {
  // Column 0 continuous 0..7, column 1 an indicator, column 2 constant.
  std::vector<std::vector<float>> rows;
  for (int t = 0; t < 8; ++t) {
    rows.push_back({static_cast<float>(t), static_cast<float>(t % 2), 3.0f});
  }
  auto map = AttributeMap::Fit({Sequence(rows)}, 3, {.bins = 4});
  ASSERT_TRUE(map.ok()) << map.status();
  EXPECT_THAT(map->edge_counts(), ElementsAre(3, AttributeMap::kIndicator, 0));
  EXPECT_THAT(map->edges(), ElementsAre(2.0f, 4.0f, 6.0f));
  // bias + 4 bins + 1 indicator + 1 constant bin.
  EXPECT_EQ(map->num_attributes(), 7);
  std::vector<int32_t> out(map->max_active());
  const float a[] = {0.5f, 1.0f, 3.0f};
  ASSERT_EQ(map->Extract(a, out.data()), 4);
  EXPECT_THAT(std::vector<int32_t>(out.begin(), out.begin() + 4),
              ElementsAre(0, 1, 5, 6));
  const float b[] = {6.0f, 0.0f, -9.0f};  // on an edge: the upper bin
  ASSERT_EQ(map->Extract(b, out.data()), 3);
  EXPECT_THAT(std::vector<int32_t>(out.begin(), out.begin() + 3),
              ElementsAre(0, 4, 6));
  const float c[] = {-100.0f, 0.0f, 3.0f};
  ASSERT_EQ(map->Extract(c, out.data()), 3);
  EXPECT_EQ(out[1], 1);
}

TEST(AttributeMapTest, SkewedColumnsGetNoEmptyBins) {
  std::vector<std::vector<float>> rows;
  for (int t = 0; t < 100; ++t) rows.push_back({t < 70 ? 0.0f : 0.5f * t});
  auto map = AttributeMap::Fit({Sequence(rows)}, 1, {.bins = 6});
  ASSERT_TRUE(map.ok());
  // Only the top 30% is above the minimum: one edge, at the 5/6 quantile.
  EXPECT_THAT(map->edges(), ElementsAre(41.5f));
}

TEST(AttributeMapTest, FromBinsRoundTripsAndRefusesBadBins) {
  auto map = AttributeMap::FromBins({2, -1, 1}, {0.0f, 1.0f, 5.0f});
  ASSERT_TRUE(map.ok()) << map.status();
  EXPECT_EQ(map->num_attributes(), 1 + 3 + 1 + 2);
  auto missing = AttributeMap::FromBins({2, 1}, {0.0f, 1.0f});
  ASSERT_FALSE(missing.ok());
  EXPECT_THAT(missing.status().message(), HasSubstr("crf.bin_edges"));
  auto unsorted = AttributeMap::FromBins({2}, {1.0f, 0.0f});
  ASSERT_FALSE(unsorted.ok());
  EXPECT_THAT(unsorted.status().message(), HasSubstr("strictly increasing"));
  auto bad = AttributeMap::FromBins({-2}, {});
  ASSERT_FALSE(bad.ok());
  EXPECT_THAT(bad.status().message(), HasSubstr("crf.bin_counts[0]"));
}

TEST(AttributeMapTest, FitRefusesBadInput) {
  LabelledSequence s = Sequence({{1.0f, 2.0f}});
  EXPECT_FALSE(AttributeMap::Fit({s}, 3).ok());
  EXPECT_FALSE(AttributeMap::Fit({s}, 2, {.bins = 1}).ok());
  EXPECT_FALSE(AttributeMap::Fit({}, 2).ok());
  s.x(0, 1) = std::numeric_limits<float>::quiet_NaN();
  auto nan = AttributeMap::Fit({s}, 2);
  ASSERT_FALSE(nan.ok());
  EXPECT_THAT(nan.status().message(), HasSubstr("feature 1"));
}

TEST(ExtractSequencesTest, BuildsContiguousArrays) {
  LabelledSequence a = Sequence({{0.0f}, {1.0f}, {2.0f}});
  a.y = {0, 1, 1};
  LabelledSequence b = Sequence({{3.0f}});
  b.y = {1};
  auto map = AttributeMap::Fit({a, b}, 1, {.bins = 2});
  ASSERT_TRUE(map.ok());
  auto data = ExtractSequences(*map, {a, b}, 2);
  ASSERT_TRUE(data.ok()) << data.status();
  EXPECT_THAT(data->seq_begin, ElementsAre(0, 3, 4));
  EXPECT_THAT(data->step_begin, ElementsAre(0, 2, 4, 6, 8));
  EXPECT_THAT(data->labels, ElementsAre(0, 1, 1, 1));
  EXPECT_EQ(data->max_length, 3);
  EXPECT_EQ(data->num_attributes, 3);
  EXPECT_THAT(data->attrs, ElementsAre(0, 1, 0, 1, 0, 2, 0, 2));
  b.y = {2};
  auto bad = ExtractSequences(*map, {a, b}, 2);
  ASSERT_FALSE(bad.ok());
  EXPECT_THAT(bad.status().message(), HasSubstr("label 2"));
}

}  // namespace
}  // namespace wentwrong::crf
