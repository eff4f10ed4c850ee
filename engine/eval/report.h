// The evaluation report: the printed table, report.md, results.json and the
// heatmaps (docs/evaluation.md describes every file).
#pragma once

#include <filesystem>
#include <string>

#include "absl/status/status.h"
#include "engine/eval/heatmap.h"
#include "engine/eval/summary.h"

namespace wentwrong::eval {

// The paper's table as text: for precision, recall and F-score, one row per
// engine; one column per class and Overall, each "mean (std)"; then the case
// accuracies and training time of every engine.
std::string FormatTable(const EvalReport& report);

// results.json: {"data", "splits", "engines": {<engine>: {"steps": {<class>:
// {"precision": {"mean", "std"}, "recall", "f1"}, …, "overall"}, "cases":
// {"labels", "confusion", "accuracy"}, "cases_all": {…}, "train_seconds"},
// …}} plus the fields docs/evaluation.md lists. Pretty-printed, with keys in
// a fixed order.
std::string ResultsJson(const EvalReport& report);

// report.md: the settings, the table, the case accuracies, and per engine the
// confusion matrices with their heatmaps (<engine>.<kind>.png beside it).
std::string ReportMarkdown(const EvalReport& report);

// The heatmap file of `engine` for kind "steps", "cases" or "cases_all".
std::string HeatmapFileName(const std::string& engine, const std::string& kind);

// Writes report.md, results.json and three heatmaps per engine into `dir`
// (created if needed). Internal naming the file on an I/O error.
[[nodiscard]] absl::Status WriteReport(const EvalReport& report,
                                       const std::filesystem::path& dir,
                                       const HeatmapOptions& heatmap = {});

}  // namespace wentwrong::eval
