#include "engine/eval/report.h"

#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "nlohmann/json.hpp"

namespace wentwrong::eval {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;
using ::testing::Not;

SplitOutcome Outcome(const Labels& gold, const Labels& predicted) {
  SplitOutcome s;
  s.steps = ConfusionMatrix(3);
  s.cases = ConfusionMatrix(3);
  s.cases_all = ConfusionMatrix(3);
  s.train_seconds = 1.5;
  EXPECT_TRUE(s.steps.AddLabels(gold, predicted).ok());
  EXPECT_TRUE(s.cases.Add(1, 1).ok());
  EXPECT_TRUE(s.cases.Add(2, 1).ok());
  EXPECT_TRUE(s.cases_all.Merge(s.cases).ok());
  EXPECT_TRUE(s.cases_all.Add(0, 0).ok());
  return s;
}

EvalReport SampleReport() {
  EvalReport r;
  r.data = "sample";
  r.splits = 2;
  r.train_fraction = 0.8;
  r.seed = 1;
  r.classes = {"SAFE", "LOC", "DIS"};
  r.episodes = 10;
  r.test_episodes = 2;
  for (const char* engine : {"lstm", "hmm"}) {
    std::vector<SplitOutcome> splits;
    splits.push_back(Outcome({0, 0, 1, 2}, {0, 1, 1, 2}));
    splits.push_back(Outcome({0, 0, 1, 2}, {0, 0, 1, 1}));
    absl::StatusOr<EngineSummary> s = SummariseEngine(engine, 3, splits);
    EXPECT_TRUE(s.ok());
    r.engines.push_back(*s);
  }
  return r;
}

TEST(ReportTest, ResultsJsonHasTheDocumentedShape) {
  const EvalReport report = SampleReport();
  const nlohmann::json j = nlohmann::json::parse(ResultsJson(report));
  EXPECT_EQ(j["data"], "sample");
  EXPECT_EQ(j["splits"], 2);
  ASSERT_TRUE(j["engines"].is_object());
  ASSERT_EQ(j["engines"].size(), 2u);
  for (const char* engine : {"lstm", "hmm"}) {
    const nlohmann::json& e = j["engines"][engine];
    for (const char* cls : {"SAFE", "LOC", "DIS", "overall"}) {
      for (const char* metric : {"precision", "recall", "f1"}) {
        ASSERT_TRUE(e["steps"][cls][metric]["mean"].is_number())
            << engine << " " << cls << " " << metric;
        ASSERT_TRUE(e["steps"][cls][metric]["std"].is_number());
      }
    }
    for (const char* kind : {"cases", "cases_all"}) {
      EXPECT_EQ(e[kind]["labels"],
                nlohmann::json::array({"SAFE", "LOC", "DIS"}));
      ASSERT_EQ(e[kind]["confusion"].size(), 3u);
      for (const auto& row : e[kind]["confusion"]) ASSERT_EQ(row.size(), 3u);
      EXPECT_TRUE(e[kind]["accuracy"]["mean"].is_number());
      EXPECT_TRUE(e[kind]["accuracy"]["std"].is_number());
    }
    EXPECT_TRUE(e["train_seconds"].is_number());
  }
  const nlohmann::json& lstm = j["engines"]["lstm"];
  // Two splits, each with one LOC case right and one DIS case called LOC.
  EXPECT_EQ(lstm["cases"]["confusion"][1][1], 2);
  EXPECT_EQ(lstm["cases"]["confusion"][2][1], 2);
  EXPECT_DOUBLE_EQ(lstm["cases"]["accuracy"]["mean"].get<double>(), 0.5);
  EXPECT_DOUBLE_EQ(lstm["cases_all"]["accuracy"]["mean"].get<double>(),
                   2.0 / 3);
  EXPECT_DOUBLE_EQ(lstm["train_seconds"].get<double>(), 1.5);
  // SAFE recall: 1/2 (split 1) and 1 (split 2); LOC precision 1/2 in both.
  EXPECT_DOUBLE_EQ(lstm["steps"]["SAFE"]["recall"]["mean"].get<double>(), 0.75);
  EXPECT_DOUBLE_EQ(lstm["steps"]["LOC"]["precision"]["mean"].get<double>(),
                   0.5);
  EXPECT_DOUBLE_EQ(lstm["steps"]["LOC"]["precision"]["std"].get<double>(), 0);
  EXPECT_EQ(lstm["step_confusion"]["confusion"][0][1], 1);
}

TEST(ReportTest, TableHasARowPerEngineAndMetric) {
  const std::string table = FormatTable(SampleReport());
  EXPECT_THAT(table, HasSubstr("Overall"));
  EXPECT_THAT(table, HasSubstr("F-score    lstm"));
  EXPECT_THAT(table, HasSubstr("recall     hmm"));
  EXPECT_THAT(table, HasSubstr("0.50 (0.00)"));  // case accuracy
}

TEST(ReportTest, WritesEveryFileAndReadableHeatmaps) {
  const fs::path dir = fs::temp_directory_path() /
                       ("ww_report_test_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  const EvalReport report = SampleReport();
  ASSERT_TRUE(WriteReport(report, dir).ok());
  EXPECT_TRUE(fs::exists(dir / "results.json"));
  std::ifstream md(dir / "report.md");
  const std::string text{std::istreambuf_iterator<char>(md), {}};
  EXPECT_THAT(text, HasSubstr("| F-score | lstm |"));
  EXPECT_THAT(text, HasSubstr("](lstm.steps.png)"));
  for (const char* engine : {"lstm", "hmm"}) {
    for (const char* kind : {"steps", "cases", "cases_all"}) {
      const cv::Mat img =
          cv::imread((dir / HeatmapFileName(engine, kind)).string());
      ASSERT_FALSE(img.empty()) << engine << " " << kind;
      EXPECT_GE(img.cols, 3 * 110);
      // The case matrices leave out the empty SAFE row.
      const int rows = std::string(kind) == "cases" ? 2 : 3;
      EXPECT_EQ(img.rows, 80 + rows * 110 + 20) << kind;
    }
  }
  fs::remove_all(dir);
}

EvalReport WithDetection() {
  EvalReport r = SampleReport();
  DetectionSummary d;
  d.window = 10;
  d.states = 3;
  d.false_alarm_rate = 0.001;
  d.persistence = 3;
  for (const char* method : {"nominal", "rules", "combined"}) {
    DetectionFigures f;
    f.method = method;
    f.anomalous_episodes = 4;
    f.safe_episodes = 2;
    f.detected = 3;
    f.detection_rate = 0.75;
    f.delay_mean_s = 1.25;
    f.delay_median_s = 0.5;
    f.safe_alarmed = 1;
    f.safe_false_alarm_rate = 0.5;
    f.early = 1;
    f.early_false_alarm_rate = 0.25;
    f.by_cause.push_back({"LOC", 4, 3, 0.75, 1.25, 0.5});
    d.methods.push_back(f);
  }
  r.detection = d;
  return r;
}

TEST(ReportTest, DetectionAppearsInEveryOutputWhenScored) {
  const nlohmann::json plain =
      nlohmann::json::parse(ResultsJson(SampleReport()));
  EXPECT_FALSE(plain.contains("detection"));
  EXPECT_THAT(FormatTable(SampleReport()), Not(HasSubstr("detection")));

  const EvalReport report = WithDetection();
  const nlohmann::json j = nlohmann::json::parse(ResultsJson(report));
  ASSERT_TRUE(j.contains("detection"));
  const nlohmann::json& d = j["detection"];
  EXPECT_EQ(d["window"], 10);
  EXPECT_EQ(d["persistence"], 3);
  EXPECT_DOUBLE_EQ(d["early_tolerance_s"].get<double>(), 1.0);
  for (const char* method : {"nominal", "rules", "combined"}) {
    const nlohmann::json& m = d["methods"][method];
    EXPECT_EQ(m["detected"], 3) << method;
    EXPECT_EQ(m["anomalous_episodes"], 4);
    EXPECT_EQ(m["safe_episodes"], 2);
    EXPECT_DOUBLE_EQ(m["detection_rate"].get<double>(), 0.75);
    EXPECT_DOUBLE_EQ(m["delay_mean_s"].get<double>(), 1.25);
    EXPECT_DOUBLE_EQ(m["delay_median_s"].get<double>(), 0.5);
    EXPECT_DOUBLE_EQ(m["safe_false_alarm_rate"].get<double>(), 0.5);
    EXPECT_DOUBLE_EQ(m["early_false_alarm_rate"].get<double>(), 0.25);
    EXPECT_EQ(m["by_cause"]["LOC"]["episodes"], 4);
    EXPECT_EQ(m["by_cause"]["LOC"]["detected"], 3);
    EXPECT_DOUBLE_EQ(m["by_cause"]["LOC"]["delay_mean_s"].get<double>(), 1.25);
  }
  // The engines keep their shape.
  EXPECT_EQ(j["engines"].size(), 2u);

  const std::string table = FormatTable(report);
  EXPECT_THAT(table, HasSubstr("detection"));
  EXPECT_THAT(table, HasSubstr("nominal    0.75"));
  EXPECT_THAT(table, HasSubstr("1.25 s"));
  const std::string md = ReportMarkdown(report);
  EXPECT_THAT(md, HasSubstr("## Detection"));
  EXPECT_THAT(md, HasSubstr("| combined | 0.75 (3/4) | 1.25 | 0.50 | "
                            "0.50 (1/2) | 0.25 (1/4) |"));
  EXPECT_THAT(md, HasSubstr("| rules | LOC | 0.75 (3/4) | 1.25 | 0.50 |"));
}

TEST(HeatmapTest, RefusesMismatchedLabels) {
  ConfusionMatrix m(2);
  EXPECT_EQ(WriteConfusionHeatmap("/nonexistent/x.png", m, {"a"}, "t").code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(
      WriteConfusionHeatmap("/nonexistent/x.png", m, {"a", "b"}, "t").code(),
      absl::StatusCode::kInternal);
}

}  // namespace
}  // namespace wentwrong::eval
