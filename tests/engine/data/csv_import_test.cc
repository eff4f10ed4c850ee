#include "engine/data/csv_import.h"

#include <filesystem>
#include <sstream>
#include <string>

#include "gmock/gmock.h"
#include "google/protobuf/util/message_differencer.h"
#include "gtest/gtest.h"
#include "tests/engine/data/test_episodes.h"

namespace wentwrong {
namespace {

using ::google::protobuf::util::MessageDifferencer;
using ::testing::ElementsAre;
using ::testing::HasSubstr;

CsvImportOptions RowLabels() {
  CsvImportOptions options;
  options.episode_column = "run";
  options.time_column = "time";
  options.label_column = "label";
  return options;
}

absl::StatusOr<Dataset> Import(const std::string& csv,
                               const CsvImportOptions& options = RowLabels()) {
  std::istringstream in(csv);
  return ImportCsv(in, options);
}

void ExpectError(const std::string& csv, const std::string& part,
                 const CsvImportOptions& options = RowLabels()) {
  const auto imported = Import(csv, options);
  ASSERT_FALSE(imported.ok()) << "imported: " << csv;
  EXPECT_EQ(imported.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(imported.status().message()), HasSubstr(part));
}

double Numeric(const Episode& e, int step, const std::string& name) {
  return e.steps[step].observation().generic().numeric().at(name);
}

constexpr char kCsv[] =
    "run,time,current,label,speed\n"
    "a,0.0,1.5,OK,10\n"
    "b,0.0,2.5,OK,-3e-2\n"
    "a,0.2,1.75,JAM,11\n"  // out of time order: sorted into place
    "a,0.1,1.25,OK,12\n"
    "b,0.1,2.0,OK,0.125\n"
    "a,0.3,1.0,JAM,13\n";

TEST(CsvImportTest, GroupsSortsAndLabels) {
  const auto d = Import(kCsv);
  ASSERT_TRUE(d.ok()) << d.status();
  EXPECT_THAT(d->info.classes(), ElementsAre("SAFE", "JAM", "OK"));
  EXPECT_THAT(d->info.numeric_names(), ElementsAre("current", "speed"));
  EXPECT_EQ(d->info.observation_kind(), "generic");
  ASSERT_EQ(d->episodes.size(), 2u);
  const Episode& a = d->episodes[0];
  EXPECT_EQ(a.info.id(), "a");
  EXPECT_EQ(a.info.steps(), 4u);
  EXPECT_EQ(a.info.cause(), "JAM");
  EXPECT_EQ(a.info.onset_step(), 0);  // "OK" is not the safe label here
  EXPECT_DOUBLE_EQ(a.steps[1].observation().t(), 0.1);
  EXPECT_DOUBLE_EQ(Numeric(a, 1, "current"), 1.25);
  EXPECT_DOUBLE_EQ(Numeric(a, 2, "speed"), 11);
  EXPECT_DOUBLE_EQ(Numeric(d->episodes[1], 0, "speed"), -0.03);
}

TEST(CsvImportTest, SafeLabelCauseAndOnset) {
  CsvImportOptions options = RowLabels();
  options.safe_label = "OK";
  const auto d = Import(kCsv, options);
  ASSERT_TRUE(d.ok()) << d.status();
  EXPECT_THAT(d->info.classes(), ElementsAre("OK", "JAM"));
  const Episode& a = d->episodes[0];
  EXPECT_EQ(a.info.cause(), "JAM");
  EXPECT_EQ(a.info.onset_step(), 2);
  EXPECT_DOUBLE_EQ(a.info.onset_t(), 0.2);
  const Episode& b = d->episodes[1];
  EXPECT_EQ(b.info.cause(), "OK");
  EXPECT_FALSE(b.info.has_onset_step());
  EXPECT_FALSE(b.info.has_onset_t());
}

TEST(CsvImportTest, CauseIsTheMostFrequentAnomaly) {
  CsvImportOptions options = RowLabels();
  const auto d = Import(
      "run,time,x,label\n"
      "e,1,0,SAFE\ne,2,0,B\ne,3,0,A\ne,4,0,A\ne,5,0,B\ne,6,0,A\n",
      options);
  ASSERT_TRUE(d.ok()) << d.status();
  EXPECT_EQ(d->episodes[0].info.cause(), "A");
  EXPECT_EQ(d->episodes[0].info.onset_step(), 1);  // the first non-safe step
}

TEST(CsvImportTest, RoundTripsThroughTheDatasetFolder) {
  CsvImportOptions options = RowLabels();
  options.categorical_columns = {"mode"};
  options.safe_label = "OK";
  const auto d = Import(
      "run,time,current,mode,label\n"
      "r1,0,0.1,slow,OK\n"
      "r1,1,0.30000000000000004,fast,OK\n"
      "r1,2,1e-300,fast,JAM\n"
      "r2,0,-7,slow,OK\n",
      options);
  ASSERT_TRUE(d.ok()) << d.status();
  ASSERT_EQ(d->info.categorical_size(), 1);
  EXPECT_THAT(d->info.categorical(0).values(), ElementsAre("fast", "slow"));
  EXPECT_EQ(
      d->episodes[0].steps[1].observation().generic().categorical().at("mode"),
      "fast");
  const auto dir = testing::FreshDir();
  ASSERT_TRUE(WriteDataset(*d, dir).ok());
  const auto back = ReadDataset(dir);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_TRUE(MessageDifferencer::Equals(d->info, back->info));
  ASSERT_EQ(back->episodes.size(), 2u);
  for (size_t i = 0; i < 2; ++i) {
    EXPECT_TRUE(MessageDifferencer::Equals(d->episodes[i].info,
                                           back->episodes[i].info));
    ASSERT_EQ(back->episodes[i].steps.size(), d->episodes[i].steps.size());
    for (size_t t = 0; t < d->episodes[i].steps.size(); ++t) {
      EXPECT_TRUE(MessageDifferencer::Equals(d->episodes[i].steps[t],
                                             back->episodes[i].steps[t]));
    }
  }
  EXPECT_EQ(Numeric(back->episodes[0], 1, "current"), 0.30000000000000004);
  EXPECT_EQ(Numeric(back->episodes[0], 2, "current"), 1e-300);
}

TEST(CsvImportTest, EpisodeLabelColumn) {
  CsvImportOptions options = RowLabels();
  options.label_column.clear();
  options.episode_label_column = "outcome";
  const auto d = Import(
      "run,time,x,outcome\n"
      "p,0,1,SAFE\nq,0,1,LOC\np,1,2,SAFE\nq,1,2,LOC\n",
      options);
  ASSERT_TRUE(d.ok()) << d.status();
  EXPECT_EQ(d->episodes[1].info.cause(), "LOC");
  EXPECT_EQ(d->episodes[1].info.onset_step(), 0);
  EXPECT_EQ(d->episodes[1].steps[1].label(), "LOC");
  EXPECT_EQ(d->episodes[0].info.cause(), "SAFE");
  ExpectError("run,time,x,outcome\np,0,1,SAFE\np,1,2,LOC\n",
              "line 3: column \"outcome\": episode \"p\" has label \"LOC\" "
              "here but \"SAFE\" on line 2",
              options);
}

TEST(CsvImportTest, Rfc4180Quoting) {
  const auto d = Import(
      "\xEF\xBB\xBF\"run\",time,x,label\r\n"
      "\"a, \"\"the first\"\"\",0,\"1.5\",\"multi\nline\"\r\n"
      "\"a, \"\"the first\"\"\",1,2,SAFE\r\n"
      "\n"
      "b/2,0,3,SAFE");  // no final line break
  ASSERT_TRUE(d.ok()) << d.status();
  ASSERT_EQ(d->episodes.size(), 2u);
  EXPECT_EQ(d->episodes[0].info.id(), "a___the_first_");
  EXPECT_THAT(d->episodes[0].info.note(), HasSubstr("a, \"the first\""));
  EXPECT_EQ(d->episodes[0].steps[0].label(), "multi\nline");
  EXPECT_DOUBLE_EQ(Numeric(d->episodes[0], 0, "x"), 1.5);
  EXPECT_EQ(d->episodes[1].info.id(), "b_2");
}

TEST(CsvImportTest, SanitisedIdsStayUnique) {
  const auto d = Import("run,time,x,label\na b,0,1,S\na/b,0,1,S\n.x,0,1,S\n");
  ASSERT_TRUE(d.ok()) << d.status();
  EXPECT_EQ(d->episodes[0].info.id(), "a_b");
  EXPECT_EQ(d->episodes[1].info.id(), "a_b-2");
  EXPECT_EQ(d->episodes[2].info.id(), "_x");
}

TEST(CsvImportTest, NonNumericValue) {
  ExpectError("run,time,current,label\na,0,1,S\na,1,high,S\n",
              "line 3: column \"current\": \"high\" is not a number");
}

TEST(CsvImportTest, NonFiniteValue) {
  ExpectError("run,time,current,label\na,0,nan,S\n",
              "line 2: column \"current\": \"nan\" is not a finite number");
  ExpectError("run,time,current,label\na,inf,1,S\n",
              "line 2: column \"time\": \"inf\" is not a finite number");
}

TEST(CsvImportTest, EmptyNumericValue) {
  ExpectError("run,time,current,label\na,0,,S\n",
              "line 2: column \"current\": \"\" is not a number");
}

TEST(CsvImportTest, MissingColumn) {
  ExpectError("run,t,current,label\na,0,1,S\n",
              "missing column \"time\" (time column); the header has: run, t, "
              "current, label");
  CsvImportOptions options = RowLabels();
  options.categorical_columns = {"colour"};
  ExpectError("run,time,current,label\na,0,1,S\n", "missing column \"colour\"",
              options);
}

TEST(CsvImportTest, RepeatedColumn) {
  ExpectError("run,time,x,x,label\n", "line 1: column \"x\" appears twice");
}

TEST(CsvImportTest, RaggedRow) {
  ExpectError("run,time,current,label\na,0,1,S\na,1,2\n",
              "line 3: ragged row: 3 fields, the header has 4");
}

// Found by fuzz/csv_import_fuzz: a short row was refused as ragged only
// after its episode field had been read, past the end of the row's fields
// (a heap use after free under AddressSanitizer when the episode column is
// not among the first fields and the row before held a long value there).
TEST(CsvImportTest, ShortRowBeforeTheEpisodeColumn) {
  ExpectError(
      "time,current,run,label\n0,1,a-long-episode-name-on-the-heap,S\n0\n",
      "line 3: ragged row: 1 fields, the header has 4");
}

TEST(CsvImportTest, EmptyFile) {
  ExpectError("", "empty file");
  ExpectError("\n\n", "empty file");
  ExpectError("run,time,current,label\n", "no data rows");
}

TEST(CsvImportTest, NoFeatureColumns) {
  ExpectError("run,time,label\na,0,S\n", "no feature columns");
}

TEST(CsvImportTest, DuplicateTimesInAnEpisode) {
  ExpectError("run,time,x,label\na,0,1,S\nb,0,1,S\na,0,2,S\n",
              "line 4: episode \"a\" has two rows at time 0 (the other on "
              "line 2)");
}

TEST(CsvImportTest, EmptyEpisodeOrLabelValue) {
  ExpectError("run,time,x,label\n,0,1,S\n", "line 2: column \"run\": empty");
  ExpectError("run,time,x,label\na,0,1, \n", "line 2: column \"label\": empty");
}

TEST(CsvImportTest, EmptyCategory) {
  CsvImportOptions options = RowLabels();
  options.categorical_columns = {"mode"};
  ExpectError("run,time,mode,label\na,0,fast,S\na,1,,S\n",
              "line 3: column \"mode\": empty category", options);
}

TEST(CsvImportTest, UnclosedQuote) {
  ExpectError("run,time,x,label\na,0,1,\"S\n",
              "line 2: quoted field is not "
              "closed");
  ExpectError("run,time,x,label\na,0,\"1\"2,S\n",
              "line 2: unexpected character after a closing quote");
}

TEST(CsvImportTest, Limits) {
  CsvImportOptions options = RowLabels();
  options.max_rows = 2;
  ExpectError("run,time,x,label\na,0,1,S\na,1,1,S\na,2,1,S\n",
              "line 4: more than 2 rows (max_rows)", options);
  options = RowLabels();
  options.max_columns = 3;
  ExpectError("run,time,x,label\n", "more than 3 columns (max_columns)",
              options);
  options = RowLabels();
  options.max_field_bytes = 5;
  ExpectError("run,time,x,label\na,0,123456,S\n",
              "line 2: field longer than 5 bytes", options);
}

TEST(CsvImportTest, OptionsAreChecked) {
  CsvImportOptions options = RowLabels();
  options.episode_label_column = "label";
  ExpectError(kCsv, "exactly one of", options);
  options = RowLabels();
  options.time_column = "run";
  ExpectError(kCsv, "must differ", options);
  options = RowLabels();
  options.categorical_columns = {"time"};
  ExpectError(kCsv, "another role", options);
}

}  // namespace
}  // namespace wentwrong
