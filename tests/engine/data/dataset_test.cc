#include "engine/data/dataset.h"

#include <filesystem>
#include <string>

#include "absl/strings/str_cat.h"
#include "gmock/gmock.h"
#include "google/protobuf/util/message_differencer.h"
#include "gtest/gtest.h"
#include "tests/engine/data/test_episodes.h"

namespace wentwrong {
namespace {

namespace fs = std::filesystem;
using ::google::protobuf::util::MessageDifferencer;
using testing::FreshDir;
using ::testing::HasSubstr;
using testing::ReplaceLine;
using testing::WriteText;

Dataset TinyManipulation() {
  Dataset d;
  d.info = testing::ManipulationInfo();
  d.episodes.push_back(testing::PickEpisode("pick-0", 6));
  d.episodes.push_back(testing::PickEpisode("pick-1", 8, "LOC", 5));
  return d;
}

Dataset TinyGeneric() {
  Dataset d;
  d.info = testing::GenericInfo();
  d.episodes.push_back(testing::GenericEpisode("run_1", 4));
  d.episodes.push_back(testing::GenericEpisode("run_2", 3));
  return d;
}

void ExpectSame(const Dataset& a, const Dataset& b) {
  EXPECT_TRUE(MessageDifferencer::Equals(a.info, b.info));
  ASSERT_EQ(a.episodes.size(), b.episodes.size());
  for (size_t i = 0; i < a.episodes.size(); ++i) {
    EXPECT_TRUE(
        MessageDifferencer::Equals(a.episodes[i].info, b.episodes[i].info))
        << a.episodes[i].info.ShortDebugString() << " vs "
        << b.episodes[i].info.ShortDebugString();
    ASSERT_EQ(a.episodes[i].steps.size(), b.episodes[i].steps.size());
    for (size_t t = 0; t < a.episodes[i].steps.size(); ++t) {
      EXPECT_TRUE(MessageDifferencer::Equals(a.episodes[i].steps[t],
                                             b.episodes[i].steps[t]));
    }
  }
}

// Writes `dataset` and returns its folder, for tests that then break a file.
fs::path Written(const Dataset& dataset) {
  const fs::path dir = FreshDir();
  EXPECT_TRUE(WriteDataset(dataset, dir).ok());
  return dir;
}

void ExpectInvalid(const fs::path& dir, const std::string& part1,
                   const std::string& part2,
                   const DatasetReadOptions& options = {}) {
  const auto read = ReadDataset(dir, options);
  ASSERT_FALSE(read.ok());
  EXPECT_EQ(read.status().code(), absl::StatusCode::kInvalidArgument)
      << read.status();
  EXPECT_THAT(std::string(read.status().message()), HasSubstr(part1));
  EXPECT_THAT(std::string(read.status().message()), HasSubstr(part2));
}

TEST(DatasetTest, ManipulationRoundTrip) {
  const Dataset d = TinyManipulation();
  const fs::path dir = Written(d);
  const auto read = ReadDataset(dir);
  ASSERT_TRUE(read.ok()) << read.status();
  ExpectSame(d, *read);
}

TEST(DatasetTest, GenericRoundTrip) {
  const Dataset d = TinyGeneric();
  const fs::path dir = Written(d);
  const auto read = ReadDataset(dir);
  ASSERT_TRUE(read.ok()) << read.status();
  ExpectSame(d, *read);
}

TEST(DatasetTest, ExactDoublesSurvive) {
  Dataset d = TinyGeneric();
  (*d.episodes[0]
        .steps[1]
        .mutable_observation()
        ->mutable_generic()
        ->mutable_numeric())["speed"] = 0.1 + 0.2;
  d.episodes[0].steps[2].mutable_observation()->set_t(1.0000000000000002);
  const auto read = ReadDataset(Written(d));
  ASSERT_TRUE(read.ok()) << read.status();
  EXPECT_EQ(
      read->episodes[0].steps[1].observation().generic().numeric().at("speed"),
      0.1 + 0.2);
  EXPECT_EQ(read->episodes[0].steps[2].observation().t(), 1.0000000000000002);
}

TEST(DatasetTest, MapEntriesAreWrittenSortedByKey) {
  Dataset d;
  d.info.add_classes("SAFE");
  d.info.set_observation_kind(kGenericKind);
  Episode& e = d.episodes.emplace_back();
  e.info.set_id("e");
  e.info.set_cause("SAFE");
  e.info.set_steps(1);
  auto* numeric = e.steps.emplace_back()
                      .mutable_observation()
                      ->mutable_generic()
                      ->mutable_numeric();
  e.steps[0].set_label("SAFE");
  std::string expected;
  for (char c = 'z'; c >= 'a'; --c) {
    d.info.add_numeric_names(std::string(1, c));
    (*numeric)[std::string(1, c)] = c;
  }
  for (char c = 'a'; c <= 'z'; ++c) {
    expected += absl::StrCat(expected.empty() ? "" : ",", "\"",
                             std::string(1, c), "\":", static_cast<int>(c));
  }
  const std::string text =
      testing::ReadText(Written(d) / "episodes" / "e.jsonl");
  EXPECT_THAT(text, HasSubstr(expected));
}

TEST(DatasetTest, BlankLinesAreSkippedAndLinesStillCounted) {
  const fs::path dir = Written(TinyManipulation());
  const fs::path file = dir / "episodes" / "pick-0.jsonl";
  WriteText(file, "\n" + testing::ReadText(file) + "\r\n\n");
  ASSERT_TRUE(ReadDataset(dir).ok());
  ReplaceLine(file, 4, R"({"label": "SAFE", "bogus": 1})");
  ExpectInvalid(dir, "pick-0.jsonl:4:", "bogus");
}

TEST(DatasetTest, BadJsonLine) {
  const fs::path dir = Written(TinyManipulation());
  ReplaceLine(dir / "episodes" / "pick-1.jsonl", 3, "{\"observation\": {");
  ExpectInvalid(dir, "pick-1.jsonl:3:", "invalid JSON");
}

TEST(DatasetTest, UnknownFieldIsNamed) {
  const fs::path dir = Written(TinyManipulation());
  ReplaceLine(dir / "episodes" / "pick-0.jsonl", 2,
              R"({"observation":{"t":0.1,"manipulation":{"laser":1}},)"
              R"("label":"SAFE"})");
  ExpectInvalid(dir, "pick-0.jsonl:2:", "observation.manipulation) laser");
}

TEST(DatasetTest, UnknownManifestField) {
  const fs::path dir = Written(TinyManipulation());
  ReplaceLine(dir / "manifest.jsonl", 2,
              R"({"id":"pick-1","cause":"LOC","steps":8,"onset":3})");
  ExpectInvalid(dir, "manifest.jsonl:2:", "onset");
}

TEST(DatasetTest, NaNIsRejected) {
  const fs::path dir = Written(TinyManipulation());
  ReplaceLine(dir / "episodes" / "pick-0.jsonl", 2,
              R"({"observation":{"t":0.1,"manipulation":)"
              R"({"laser_distance_m":"NaN"}},"label":"SAFE"})");
  ExpectInvalid(dir, "pick-0.jsonl:2:", "laser_distance_m is nan");
}

TEST(DatasetTest, InfinityInAnObjectIsRejected) {
  const fs::path dir = Written(TinyManipulation());
  ReplaceLine(dir / "episodes" / "pick-0.jsonl", 3,
              R"({"observation":{"t":0.2,"manipulation":{"objects":)"
              R"([{"id":"cube","position":{"y":"-Infinity"}}]}},)"
              R"("label":"SAFE"})");
  ExpectInvalid(dir, "pick-0.jsonl:3:", "objects[0].position.y is -inf");
}

TEST(DatasetTest, RepeatedObjectIdAndBadPhase) {
  const fs::path dir = Written(TinyManipulation());
  ReplaceLine(dir / "episodes" / "pick-0.jsonl", 2,
              R"({"observation":{"t":0.1,"manipulation":{"objects":)"
              R"([{"id":"cube"},{"id":"milk"},{"id":"cube"}]}},)"
              R"("label":"SAFE"})");
  ExpectInvalid(dir,
                "pick-0.jsonl:2:", "objects[2].id \"cube\" repeats objects[0]");
  ReplaceLine(dir / "episodes" / "pick-0.jsonl", 2,
              R"({"observation":{"t":0.1,"manipulation":{"action":)"
              R"({"type":"ACTION_TYPE_PUSH","phase":7}}},"label":"SAFE"})");
  ExpectInvalid(dir, "pick-0.jsonl:2:", "action.phase is 7; phases are 0..6");
}

TEST(DatasetTest, EmptyEpisode) {
  const fs::path dir = Written(TinyManipulation());
  WriteText(dir / "episodes" / "pick-0.jsonl", "\n");
  ExpectInvalid(dir, "pick-0.jsonl", "empty episode");
}

TEST(DatasetTest, LabelNotInClassSet) {
  const fs::path dir = Written(TinyManipulation());
  ReplaceLine(dir / "episodes" / "pick-1.jsonl", 6,
              R"({"observation":{"t":0.5,"manipulation":{}},"label":"FIRE"})");
  ExpectInvalid(dir, "pick-1.jsonl:6:", "label \"FIRE\" is not in the class");
}

TEST(DatasetTest, CauseNotInClassSet) {
  const fs::path dir = Written(TinyManipulation());
  ReplaceLine(dir / "manifest.jsonl", 1,
              R"({"id":"pick-0","cause":"","steps":6})");
  ExpectInvalid(dir, "manifest.jsonl:1:", "cause \"\" is not in the class");
}

TEST(DatasetTest, TimesMustIncrease) {
  const fs::path dir = Written(TinyManipulation());
  ReplaceLine(dir / "episodes" / "pick-0.jsonl", 4,
              R"({"observation":{"t":0.1,"manipulation":{}},"label":"SAFE"})");
  ExpectInvalid(dir, "pick-0.jsonl:4:", "does not increase");
}

TEST(DatasetTest, ManifestEntryWithoutFile) {
  const fs::path dir = Written(TinyManipulation());
  fs::remove(dir / "episodes" / "pick-1.jsonl");
  const auto read = ReadDataset(dir);
  ASSERT_EQ(read.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(std::string(read.status().message()),
              HasSubstr("manifest.jsonl:2: episode \"pick-1\" has no file"));
}

TEST(DatasetTest, MissingDatasetJson) {
  const fs::path dir = Written(TinyManipulation());
  fs::remove(dir / "dataset.json");
  EXPECT_EQ(ReadDataset(dir).status().code(), absl::StatusCode::kNotFound);
}

TEST(DatasetTest, StepsDisagreeWithFile) {
  const fs::path dir = Written(TinyManipulation());
  ReplaceLine(dir / "manifest.jsonl", 1,
              R"({"id":"pick-0","cause":"SAFE","steps":7})");
  ExpectInvalid(dir, "manifest.jsonl:1", "steps is 7 but the episode has 6");
}

TEST(DatasetTest, DuplicateIds) {
  const fs::path dir = Written(TinyManipulation());
  ReplaceLine(dir / "manifest.jsonl", 2,
              R"({"id":"pick-0","cause":"SAFE","steps":6})");
  ExpectInvalid(
      dir, "manifest.jsonl:2:", "duplicate id \"pick-0\" (first on line 1)");
}

TEST(DatasetTest, UnsafeIds) {
  for (const char* id : {"../evil", ".hidden", "a b", "x/y", ""}) {
    const fs::path dir = Written(TinyManipulation());
    ReplaceLine(
        dir / "manifest.jsonl", 1,
        std::string(R"({"id":")") + id + R"(","cause":"SAFE","steps":6})");
    ExpectInvalid(dir, "manifest.jsonl:1:", "is not a safe file name");
  }
}

TEST(DatasetTest, OnsetPastTheEnd) {
  const fs::path dir = Written(TinyManipulation());
  ReplaceLine(dir / "manifest.jsonl", 2,
              R"({"id":"pick-1","cause":"LOC","steps":8,"onset_step":8})");
  ExpectInvalid(dir, "manifest.jsonl:2", "onset_step 8 is past the last step");
}

TEST(DatasetTest, LineLimit) {
  const fs::path dir = Written(TinyManipulation());
  DatasetReadOptions options;
  options.max_line_bytes = 200;
  ExpectInvalid(dir, "pick-0.jsonl", "longer than 200 bytes", options);
}

TEST(DatasetTest, EpisodeLimit) {
  DatasetReadOptions options;
  options.max_episodes = 1;
  ExpectInvalid(Written(TinyManipulation()),
                "manifest.jsonl:2:", "more than 1 episodes", options);
}

TEST(DatasetTest, StepLimit) {
  DatasetReadOptions options;
  options.max_steps_per_episode = 5;
  ExpectInvalid(Written(TinyManipulation()),
                "pick-0.jsonl:6:", "more than 5 steps", options);
}

TEST(DatasetTest, GenericMissingFeatureIsNamed) {
  const fs::path dir = Written(TinyGeneric());
  ReplaceLine(dir / "episodes" / "run_1.jsonl", 2,
              R"({"observation":{"t":1,"generic":{"numeric":{"current":1},)"
              R"("categorical":{"mode":"fast"}}},"label":"OK"})");
  ExpectInvalid(dir, "run_1.jsonl:2:",
                "wrong feature count: numeric value \"speed\" of dataset.json "
                "numeric_names is missing (1 given, 2 expected)");
}

TEST(DatasetTest, GenericExtraFeatureIsNamed) {
  const fs::path dir = Written(TinyGeneric());
  ReplaceLine(dir / "episodes" / "run_2.jsonl", 1,
              R"({"observation":{"t":0,"generic":{"numeric":{"current":1,)"
              R"("speed":2,"torque":3},"categorical":{"mode":"fast"}}},)"
              R"("label":"OK"})");
  ExpectInvalid(
      dir, "run_2.jsonl:1:",
      "numeric value \"torque\" is not in dataset.json numeric_names");
}

TEST(DatasetTest, GenericUndeclaredCategory) {
  const fs::path dir = Written(TinyGeneric());
  ReplaceLine(dir / "episodes" / "run_2.jsonl", 1,
              R"({"observation":{"t":0,"generic":{"numeric":{"current":1,)"
              R"("speed":2},"categorical":{"mode":"turbo"}}},"label":"OK"})");
  ExpectInvalid(
      dir, "run_2.jsonl:1:", "categorical \"mode\" is \"turbo\", not a value");
}

TEST(DatasetTest, ObservationOfTheWrongKind) {
  const fs::path dir = Written(TinyManipulation());
  ReplaceLine(dir / "episodes" / "pick-0.jsonl", 1,
              R"({"observation":{"t":0,"generic":{}},"label":"SAFE"})");
  ExpectInvalid(dir, "pick-0.jsonl:1:", "observation.manipulation is missing");
}

TEST(DatasetTest, BadDatasetInfo) {
  const fs::path dir = Written(TinyManipulation());
  WriteText(dir / "dataset.json",
            R"({"classes":["SAFE"],"observation_kind":"video"})");
  ExpectInvalid(dir, "dataset.json", "observation_kind is \"video\"");
  WriteText(dir / "dataset.json", R"({"classes":["SAFE","LOC","SAFE"],)"
                                  R"("observation_kind":"manipulation"})");
  ExpectInvalid(dir, "dataset.json", "classes holds \"SAFE\" twice");
}

TEST(DatasetTest, InvalidDatasetWritesNothing) {
  Dataset d = TinyManipulation();
  d.episodes[1].steps[2].set_label("FIRE");
  const fs::path dir = FreshDir();
  const absl::Status status = WriteDataset(d, dir);
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(status.message()),
              HasSubstr("episode 1 \"pick-1\": step 2: label \"FIRE\""));
  EXPECT_FALSE(fs::exists(dir));
}

TEST(DatasetTest, WriteRefusesDuplicateIdsAndWrongCounts) {
  Dataset d = TinyManipulation();
  d.episodes[1] = d.episodes[0];
  EXPECT_THAT(std::string(WriteDataset(d, FreshDir()).message()),
              HasSubstr("duplicate id"));
  d = TinyManipulation();
  d.episodes[0].info.set_steps(0);
  EXPECT_THAT(std::string(WriteDataset(d, FreshDir()).message()),
              HasSubstr("steps is 0 but the episode has 6"));
}

TEST(DatasetTest, ThreadsChangeNeitherResultNorError) {
  Dataset d;
  d.info = testing::ManipulationInfo();
  for (int i = 0; i < 7; ++i) {
    d.episodes.push_back(testing::PickEpisode("e" + std::to_string(i), 5 + i));
  }
  const fs::path dir = Written(d);
  for (size_t threads : {1, 2, 3, 8}) {
    DatasetReadOptions options;
    options.threads = threads;
    const auto read = ReadDataset(dir, options);
    ASSERT_TRUE(read.ok()) << read.status();
    ExpectSame(d, *read);
  }
  ReplaceLine(dir / "episodes" / "e5.jsonl", 2, "{");
  ReplaceLine(dir / "episodes" / "e2.jsonl", 3, "{");
  for (size_t threads : {1, 2, 3, 8}) {
    DatasetReadOptions options;
    options.threads = threads;
    ExpectInvalid(dir, "e2.jsonl:3:", "invalid JSON", options);
  }
}

TEST(DatasetTest, ClassIndex) {
  const v1::DatasetInfo info = testing::ManipulationInfo();
  EXPECT_EQ(ClassIndex(info, "SAFE"), 0);
  EXPECT_EQ(ClassIndex(info, "UNB"), 3);
  EXPECT_EQ(ClassIndex(info, "unb"), -1);
}

}  // namespace
}  // namespace wentwrong
