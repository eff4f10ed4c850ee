#include "engine/eval/report.h"

#include <cstdio>
#include <fstream>
#include <system_error>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "engine/core/status_macros.h"
#include "engine/eval/verdict_report.h"
#include "nlohmann/json.hpp"

namespace wentwrong::eval {
namespace {

using Json = nlohmann::ordered_json;

struct MetricPick {
  const char* name;   // as in the JSON
  const char* title;  // as in the table
  MeanStd MetricSummary::*field;
};
constexpr MetricPick kMetrics[] = {
    {"precision", "precision", &MetricSummary::precision},
    {"recall", "recall", &MetricSummary::recall},
    {"f1", "F-score", &MetricSummary::f1},
};

// Each case matrix kind: its JSON key, its title and where it lives.
struct CaseKind {
  const char* key;
  const char* title;
  ConfusionMatrix EngineSummary::*matrix;
  MeanStd EngineSummary::*accuracy;
};
constexpr CaseKind kCaseKinds[] = {
    {"cases", "cases (anomalous episodes, majority vote)",
     &EngineSummary::cases, &EngineSummary::case_accuracy},
    {"cases_all", "cases (every episode, majority vote)",
     &EngineSummary::cases_all, &EngineSummary::case_all_accuracy},
};

std::string Cell(const MeanStd& m) {
  if (m.n == 0) return "-";
  return absl::StrFormat("%.2f (%.2f)", m.mean, m.std);
}

Json MeanStdJson(const MeanStd& m) {
  return Json{{"mean", m.mean}, {"std", m.std}};
}

Json MetricJson(const MetricSummary& s) {
  Json j;
  for (const MetricPick& p : kMetrics) j[p.name] = MeanStdJson(s.*p.field);
  return j;
}

Json CaseJson(const EvalReport& report, const EngineSummary& e,
              const CaseKind& k) {
  const ConfusionMatrix& m = e.*k.matrix;
  return Json{{"labels", report.classes},
              {"confusion", m.Rows()},
              {"accuracy", MeanStdJson(e.*k.accuracy)},
              {"episodes", m.Total()},
              {"normalised", m.RowNormalised()}};
}

Json EngineJson(const EvalReport& report, const EngineSummary& e) {
  Json j;
  Json steps;
  for (size_t c = 0; c < report.classes.size(); ++c) {
    steps[report.classes[c]] = MetricJson(e.classes[c]);
  }
  steps["overall"] = MetricJson(e.overall);
  j["steps"] = steps;
  for (const CaseKind& k : kCaseKinds) j[k.key] = CaseJson(report, e, k);
  j["train_seconds"] = e.train_seconds.mean;
  j["train_seconds_std"] = e.train_seconds.std;
  j["step_confusion"] = Json{{"labels", report.classes},
                             {"confusion", e.steps.Rows()},
                             {"normalised", e.steps.RowNormalised()}};
  j["overall_per_split"] = MetricJson(e.overall_per_split);
  return j;
}

// Appends `s` and spaces up to `width` characters (at least one space).
void Pad(const std::string& s, size_t width, std::string* out) {
  out->append(s);
  out->append(s.size() >= width ? 1 : width - s.size(), ' ');
}

std::string MarkdownMatrix(const ConfusionMatrix& m,
                           const std::vector<std::string>& labels,
                           bool skip_empty_rows) {
  std::string out =
      "| gold \\ predicted | " + absl::StrJoin(labels, " | ") + " |\n|---|";
  for (size_t i = 0; i < labels.size(); ++i) out += "---|";
  out += "\n";
  const std::vector<std::vector<double>> frac = m.RowNormalised();
  for (int g = 0; g < m.size(); ++g) {
    if (skip_empty_rows && m.RowTotal(g) == 0) continue;
    absl::StrAppend(&out, "| ", labels[g], " |");
    for (int p = 0; p < m.size(); ++p) {
      out += absl::StrFormat(" %.2f (%d) |", frac[g][p], m.at(g, p));
    }
    out += "\n";
  }
  return out;
}

void AppendStepTable(const EvalReport& report, std::string* out) {
  absl::StrAppend(
      out, "## Steps: precision, recall and F-score, mean (std) over splits",
      "\n\n| metric | engine | ", absl::StrJoin(report.classes, " | "),
      " | Overall |\n|---|---|");
  for (size_t i = 0; i <= report.classes.size(); ++i) out->append("---|");
  out->append("\n");
  for (const MetricPick& p : kMetrics) {
    for (const EngineSummary& e : report.engines) {
      absl::StrAppend(out, "| ", p.title, " | ", e.engine, " |");
      for (const MetricSummary& c : e.classes) {
        absl::StrAppend(out, " ", Cell(c.*p.field), " |");
      }
      absl::StrAppend(out, " ", Cell(e.overall.*p.field), " |\n");
    }
  }
}

void AppendCaseTable(const EvalReport& report, std::string* out) {
  out->append(
      "\n## Cases: accuracy of the majority vote, mean (std) over splits\n\n"
      "| engine | anomalous episodes | every episode | train s/split |\n"
      "|---|---|---|---|\n");
  for (const EngineSummary& e : report.engines) {
    absl::StrAppend(
        out, absl::StrFormat("| %s | %s | %s | %.2f |\n", e.engine,
                             Cell(e.case_accuracy), Cell(e.case_all_accuracy),
                             e.train_seconds.mean));
  }
  for (const EngineSummary& e : report.baselines) {
    absl::StrAppend(
        out, absl::StrFormat("| %s (baseline) | %s | %s | - |\n", e.engine,
                             Cell(e.case_accuracy), Cell(e.case_all_accuracy)));
  }
  if (!report.baselines.empty()) {
    out->append(
        "\nBaselines: off-the-shelf classifiers of whole episodes (OpenCV's "
        "normal Bayes and random trees on each episode's summarised series), "
        "trained on the same splits; they do not stream.\n");
  }
}

void AppendEngineMatrices(const EvalReport& report, const EngineSummary& e,
                          std::string* out) {
  absl::StrAppend(out, "\n## ", e.engine,
                  "\n\nSteps, summed over splits (row fraction and count):"
                  "\n\n",
                  MarkdownMatrix(e.steps, report.classes, false), "\n![",
                  e.engine, " steps](", HeatmapFileName(e.engine, "steps"),
                  ")\n");
  for (const CaseKind& k : kCaseKinds) {
    absl::StrAppend(out, "\n", k.title, ":\n\n",
                    MarkdownMatrix(e.*k.matrix, report.classes, true), "\n![",
                    e.engine, " ", k.key, "](",
                    HeatmapFileName(e.engine, k.key), ")\n");
  }
}

std::string Seconds(const DetectionFigures& f, double value) {
  return f.detected > 0 ? absl::StrFormat("%.2f", value) : std::string("-");
}

std::string Fraction(double rate, int n, int d) {
  return absl::StrFormat("%.2f (%d/%d)", rate, n, d);
}

Json DetectionJson(const DetectionSummary& d) {
  Json methods = Json::object();
  for (const DetectionFigures& f : d.methods) {
    methods[f.method] =
        Json{{"anomalous_episodes", f.anomalous_episodes},
             {"safe_episodes", f.safe_episodes},
             {"detected", f.detected},
             {"detection_rate", f.detection_rate},
             {"delay_mean_s", f.delay_mean_s},
             {"delay_median_s", f.delay_median_s},
             {"safe_alarmed", f.safe_alarmed},
             {"safe_false_alarm_rate", f.safe_false_alarm_rate},
             {"early", f.early},
             {"early_false_alarm_rate", f.early_false_alarm_rate}};
    Json by_cause = Json::object();
    for (const CauseFigures& c : f.by_cause) {
      by_cause[c.cause] = Json{{"episodes", c.episodes},
                               {"detected", c.detected},
                               {"detection_rate", c.detection_rate},
                               {"delay_mean_s", c.delay_mean_s},
                               {"delay_median_s", c.delay_median_s}};
    }
    methods[f.method]["by_cause"] = by_cause;
  }
  return Json{{"early_tolerance_s", d.early_tolerance_s},
              {"window", d.window},
              {"states", d.states},
              {"false_alarm_rate", d.false_alarm_rate},
              {"persistence", d.persistence},
              {"train_seconds", d.train_seconds},
              {"methods", methods}};
}

void AppendDetectionTable(const DetectionSummary& d, std::string* out) {
  absl::StrAppend(
      out,
      absl::StrFormat(
          "\n## Detection, test episodes pooled over splits\n\nNominal "
          "detector: window %d, %d states, target false-alarm rate %g per "
          "step; rules: persistence %d steps. Detected: a detection at or "
          "after the labelled onset; delay from the onset to it. False "
          "alarms: safe episodes with any detection, and anomalous episodes "
          "with one more than %g s before the onset.\n\n",
          d.window, d.states, d.false_alarm_rate, d.persistence,
          d.early_tolerance_s),
      "| method | detected | delay mean s | delay median s | false alarms "
      "(safe) | false alarms (early) |\n|---|---|---|---|---|---|\n");
  for (const DetectionFigures& f : d.methods) {
    absl::StrAppend(
        out, "| ", f.method, " | ",
        Fraction(f.detection_rate, f.detected, f.anomalous_episodes), " | ",
        Seconds(f, f.delay_mean_s), " | ", Seconds(f, f.delay_median_s), " | ",
        Fraction(f.safe_false_alarm_rate, f.safe_alarmed, f.safe_episodes),
        " | ",
        Fraction(f.early_false_alarm_rate, f.early, f.anomalous_episodes),
        " |\n");
  }
  out->append(
      "\nBy cause: detected, and mean and median delay in seconds.\n\n"
      "| method | cause | detected | delay mean s | delay median s |\n"
      "|---|---|---|---|---|\n");
  for (const DetectionFigures& f : d.methods) {
    for (const CauseFigures& c : f.by_cause) {
      const bool any = c.detected > 0;
      absl::StrAppend(
          out, "| ", f.method, " | ", c.cause, " | ",
          Fraction(c.detection_rate, c.detected, c.episodes), " | ",
          any ? absl::StrFormat("%.2f", c.delay_mean_s) : "-", " | ",
          any ? absl::StrFormat("%.2f", c.delay_median_s) : "-", " |\n");
    }
  }
}

}  // namespace

std::string HeatmapFileName(const std::string& engine,
                            const std::string& kind) {
  return absl::StrCat(engine, ".", kind, ".png");
}

std::string FormatTable(const EvalReport& report) {
  constexpr size_t kCol = 14;
  constexpr size_t kHead = 11;
  std::string out;
  Pad("metric", kHead, &out);
  Pad("engine", kHead, &out);
  for (const std::string& c : report.classes) Pad(c, kCol, &out);
  out.append("Overall\n");
  for (const MetricPick& p : kMetrics) {
    for (const EngineSummary& e : report.engines) {
      Pad(p.title, kHead, &out);
      Pad(e.engine, kHead, &out);
      for (const MetricSummary& c : e.classes)
        Pad(Cell(c.*p.field), kCol, &out);
      absl::StrAppend(&out, Cell(e.overall.*p.field), "\n");
    }
  }
  out.append("\n");
  Pad("engine", kHead, &out);
  Pad("cases", kCol, &out);
  Pad("cases_all", kCol, &out);
  out.append("train s/split\n");
  for (const EngineSummary& e : report.engines) {
    Pad(e.engine, kHead, &out);
    Pad(Cell(e.case_accuracy), kCol, &out);
    Pad(Cell(e.case_all_accuracy), kCol, &out);
    absl::StrAppend(&out, absl::StrFormat("%.2f\n", e.train_seconds.mean));
  }
  for (size_t e = 0; e < report.tuning.size(); ++e) {
    const TuningSummary& t = report.tuning[e];
    std::vector<int> count(t.grid.size(), 0);
    for (int g : t.chosen) ++count[g];
    absl::StrAppend(&out, "tuned ", report.engines[e].engine, ":");
    for (size_t g = 0; g < t.grid.size(); ++g) {
      absl::StrAppend(&out, g == 0 ? " " : "; ", t.grid[g], " ", count[g], "/",
                      t.chosen.size());
    }
    out.append("\n");
  }
  if (!report.consensus_rule.empty()) {
    absl::StrAppend(&out, "consensus: ", report.consensus_rule, " vote");
    for (size_t e = 0; e < report.consensus_weights.size(); ++e) {
      absl::StrAppend(
          &out, e == 0 ? "; weights " : ", ", report.engines[e].engine, " ",
          absl::StrFormat("%.2f", Summarise(report.consensus_weights[e]).mean));
    }
    out.append("\n");
  }
  for (const EngineSummary& e : report.baselines) {
    Pad(e.engine, kHead, &out);
    Pad(Cell(e.case_accuracy), kCol, &out);
    Pad(Cell(e.case_all_accuracy), kCol, &out);
    out.append("(baseline: whole episodes, does not stream)\n");
  }
  if (report.detection.has_value()) {
    out.append("\n");
    Pad("detection", kHead, &out);
    for (const char* h :
         {"detected", "delay mean", "delay median", "false (safe)"}) {
      Pad(h, kCol, &out);
    }
    out.append("false (early)\n");
    for (const DetectionFigures& f : report.detection->methods) {
      Pad(f.method, kHead, &out);
      Pad(absl::StrFormat("%.2f", f.detection_rate), kCol, &out);
      Pad(Seconds(f, f.delay_mean_s) + " s", kCol, &out);
      Pad(Seconds(f, f.delay_median_s) + " s", kCol, &out);
      Pad(absl::StrFormat("%.2f", f.safe_false_alarm_rate), kCol, &out);
      absl::StrAppend(&out,
                      absl::StrFormat("%.2f\n", f.early_false_alarm_rate));
    }
  }
  if (report.verdict.has_value()) {
    report_internal::AppendVerdictRows(*report.verdict, &out);
  }
  return out;
}

std::string ResultsJson(const EvalReport& report) {
  Json j;
  j["data"] = report.data;
  j["splits"] = report.splits;
  j["train_fraction"] = report.train_fraction;
  j["seed"] = report.seed;
  j["stratified"] = report.stratified;
  j["classes"] = report.classes;
  j["episodes"] = report.episodes;
  j["test_episodes"] = report.test_episodes;
  j["wall_seconds"] = report.wall_seconds;
  Json engines = Json::object();
  for (const EngineSummary& e : report.engines) {
    engines[e.engine] = EngineJson(report, e);
  }
  j["engines"] = engines;
  if (!report.tuning.empty()) {
    Json tuning = Json::object();
    for (size_t e = 0; e < report.tuning.size(); ++e) {
      const TuningSummary& t = report.tuning[e];
      std::vector<std::string> chosen;
      for (int g : t.chosen) chosen.push_back(t.grid[g]);
      tuning[report.engines[e].engine] =
          Json{{"grid", t.grid},
               {"chosen", chosen},
               {"inner_accuracy", t.inner_accuracy}};
    }
    j["tuning"] = tuning;
  }
  if (!report.consensus_rule.empty()) {
    Json weights = Json::object();
    for (size_t e = 0; e < report.consensus_weights.size(); ++e) {
      weights[report.engines[e].engine] =
          MeanStdJson(Summarise(report.consensus_weights[e]));
    }
    j["consensus"] = Json{{"rule", report.consensus_rule},
                          {"inner_folds", report.inner_folds},
                          {"weights", weights}};
  }
  if (!report.baselines.empty()) {
    Json baselines = Json::object();
    for (const EngineSummary& e : report.baselines) {
      Json b;
      for (const CaseKind& k : kCaseKinds) b[k.key] = CaseJson(report, e, k);
      baselines[e.engine] = b;
    }
    j["baselines"] = baselines;
  }
  if (report.detection.has_value()) {
    j["detection"] = DetectionJson(*report.detection);
  }
  if (report.verdict.has_value()) {
    j["verdict"] =
        report_internal::VerdictJson(*report.verdict, report.classes);
  }
  j["test_ids"] = report.test_ids;
  return j.dump(2, ' ', false, Json::error_handler_t::replace) + "\n";
}

std::string ReportMarkdown(const EvalReport& report) {
  std::string out = absl::StrFormat(
      "# Evaluation of %s\n\nData set `%s`: %d episodes; %d random splits "
      "(seed %d, %s), %.0f%% of the episodes for training, %d for testing "
      "per split. Run time %.1f s.\n\n",
      absl::StrJoin(
          report.engines, ", ",
          [](std::string* o, const EngineSummary& e) { o->append(e.engine); }),
      report.data, report.episodes, report.splits, report.seed,
      report.stratified ? "stratified by cause" : "not stratified",
      100 * report.train_fraction, report.test_episodes, report.wall_seconds);
  AppendStepTable(report, &out);
  AppendCaseTable(report, &out);
  if (report.detection.has_value()) {
    AppendDetectionTable(*report.detection, &out);
  }
  if (report.verdict.has_value()) {
    report_internal::AppendVerdictMarkdown(*report.verdict, report.classes,
                                           &out);
  }
  for (const EngineSummary& e : report.engines) {
    AppendEngineMatrices(report, e, &out);
  }
  return out;
}

absl::Status WriteReport(const EvalReport& report,
                         const std::filesystem::path& dir,
                         const HeatmapOptions& heatmap) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) {
    return absl::InternalError(
        absl::StrCat(dir.string(), ": cannot create: ", ec.message()));
  }
  const std::pair<const char*, std::string> files[] = {
      {"results.json", ResultsJson(report)},
      {"report.md", ReportMarkdown(report)},
  };
  for (const auto& [name, text] : files) {
    std::ofstream out(dir / name, std::ios::trunc);
    if (!(out << text) || !out.flush()) {
      return absl::InternalError(
          absl::StrCat((dir / name).string(), ": cannot write"));
    }
  }
  for (const EngineSummary& e : report.engines) {
    WW_RETURN_IF_ERROR(
        WriteConfusionHeatmap(dir / HeatmapFileName(e.engine, "steps"), e.steps,
                              report.classes, e.engine + ": steps", heatmap));
    for (const CaseKind& k : kCaseKinds) {
      HeatmapOptions options = heatmap;
      options.skip_empty_rows = true;
      WW_RETURN_IF_ERROR(WriteConfusionHeatmap(
          dir / HeatmapFileName(e.engine, k.key), e.*k.matrix, report.classes,
          absl::StrCat(e.engine, ": ", k.title), options));
    }
  }
  return absl::OkStatus();
}

}  // namespace wentwrong::eval
