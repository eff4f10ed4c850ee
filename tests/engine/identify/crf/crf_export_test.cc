#include "engine/identify/crf/crf_export.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace wentwrong::crf {
namespace {

using ::testing::ElementsAre;

TEST(CrfExportTest, WritesCrfsuiteLinesWithNamedAttributes) {
  // Feature 0 continuous with edges {1, 2}; feature 1 an indicator.
  auto map =
      AttributeMap::FromBins({2, AttributeMap::kIndicator}, {1.0f, 2.0f});
  ASSERT_TRUE(map.ok());
  const std::vector<std::string> names =
      AttributeNames(*map, {"target.laser distance", "sound=drop"});
  EXPECT_THAT(names, ElementsAre("bias", "target.laser_distance@0",
                                 "target.laser_distance@1",
                                 "target.laser_distance@2", "sound=drop"));
  LabelledSequence s;
  s.id = "e1";
  s.x.resize(2, 2);
  s.x << 0.5f, 1.0f, 2.5f, 0.0f;
  s.y = {0, 1};
  std::string out;
  ASSERT_TRUE(AppendCrfsuite(*map, names, {"SAFE", "LOC"}, s, &out).ok());
  EXPECT_EQ(out,
            "SAFE\tbias\ttarget.laser_distance@0\tsound=drop\n"
            "LOC\tbias\ttarget.laser_distance@2\n"
            "\n");
  s.y = {0, 2};
  const absl::Status bad =
      AppendCrfsuite(*map, names, {"SAFE", "LOC"}, s, &out);
  EXPECT_EQ(bad.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(bad.message(), ::testing::HasSubstr("\"e1\" step 1"));
}

}  // namespace
}  // namespace wentwrong::crf
