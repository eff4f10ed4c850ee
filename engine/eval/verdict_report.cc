#include "engine/eval/verdict_report.h"

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"

namespace wentwrong::eval::report_internal {
namespace {

using Json = nlohmann::ordered_json;

std::vector<std::string> AnswerLabels(const std::vector<std::string>& classes) {
  std::vector<std::string> labels = classes;
  labels.push_back(kUnknownCause);
  return labels;
}

std::string CauseName(int cause, const std::vector<std::string>& classes) {
  if (cause == kUnknownClass) return kUnknownCause;
  if (cause >= 0 && cause < static_cast<int>(classes.size())) {
    return classes[cause];
  }
  return absl::StrCat("class ", cause);
}

Json FiguresJson(const AnswerFigures& f,
                 const std::vector<std::string>& classes) {
  return Json{{"episodes", f.episodes},
              {"right", f.right},
              {"accuracy", f.accuracy},
              {"anomalous", f.anomalous},
              {"anomalous_right", f.anomalous_right},
              {"anomalous_accuracy", f.anomalous_accuracy},
              {"safe", f.safe},
              {"safe_right", f.safe_right},
              {"safe_accuracy", f.safe_accuracy},
              {"labels", AnswerLabels(classes)},
              {"confusion", f.confusion.Rows()},
              {"onset_errors", f.onset_errors},
              {"onset_error_mean_s", f.onset_error_mean_s},
              {"onset_error_median_s", f.onset_error_median_s}};
}

std::string Fraction(double rate, int n, int d) {
  return absl::StrFormat("%.2f (%d/%d)", rate, n, d);
}

}  // namespace

Json VerdictJson(const VerdictSummary& v,
                 const std::vector<std::string>& classes) {
  Json episodes = Json::array();
  for (const EpisodeAnswerRecord& r : v.episodes) {
    Json e{{"split", r.split + 1},
           {"id", r.id},
           {"gold", CauseName(r.gold, classes)},
           {"answer", CauseName(r.at_end.cause, classes)}};
    if (r.onset_t.has_value()) e["onset_t"] = *r.onset_t;
    if (r.at_end_onset_t.has_value()) e["answer_onset_t"] = *r.at_end_onset_t;
    if (r.detection_step.has_value()) {
      e["detection_step"] = *r.detection_step;
      if (r.detection_t.has_value()) e["detection_t"] = *r.detection_t;
    }
    if (r.at_detection.has_value()) {
      e["answer_at_detection"] = CauseName(r.at_detection->cause, classes);
    }
    episodes.push_back(std::move(e));
  }
  Json weights = Json::object();
  for (const auto& [engine, w] : v.options.weights) weights[engine] = w;
  Json gates = Json::object();
  for (const auto& [name, f] : v.at_end_by_gate) {
    gates[name] = FiguresJson(f, classes);
  }
  return Json{{"engines", v.engines},
              {"nominal_detector", v.nominal_detector},
              {"require_detection", v.options.require_detection},
              {"engines_detect", v.options.engines_detect},
              {"unknown_confidence", v.options.unknown_confidence},
              {"rule", ConsensusRuleName(v.options.rule)},
              {"weights", weights},
              {"detected", v.detected},
              {"at_end", FiguresJson(v.at_end, classes)},
              {"at_detection", FiguresJson(v.at_detection, classes)},
              {"at_end_by_gate", gates},
              {"episodes", episodes}};
}

void AppendVerdictRows(const VerdictSummary& v, std::string* out) {
  absl::StrAppend(
      out,
      absl::StrFormat(
          "\nverdict (what wentwrongd answers: %s of %s, %s, UNKNOWN below "
          "%.2f)\n",
          ConsensusRuleName(v.options.rule), absl::StrJoin(v.engines, ","),
          !v.nominal_detector            ? "no detector"
          : !v.options.require_detection ? "not gated by detection"
          : v.options.engines_detect ? "safe unless detected or engines detect"
                                     : "safe unless detected",
          v.options.unknown_confidence));
  const auto row = [&](const char* name, const AnswerFigures& f) {
    absl::StrAppend(
        out, absl::StrFormat(
                 "%-28s anomalous %s  every episode %s  safe %s  "
                 "onset error median %.2f s\n",
                 name,
                 Fraction(f.anomalous_accuracy, f.anomalous_right, f.anomalous),
                 Fraction(f.accuracy, f.right, f.episodes),
                 Fraction(f.safe_accuracy, f.safe_right, f.safe),
                 f.onset_error_median_s));
  };
  row("at End", v.at_end);
  if (v.nominal_detector) row("at detect.", v.at_detection);
  for (const auto& [name, f] : v.at_end_by_gate) {
    row(absl::StrCat("gate: ", name).c_str(), f);
  }
}

void AppendVerdictMarkdown(const VerdictSummary& v,
                           const std::vector<std::string>& classes,
                           std::string* out) {
  absl::StrAppend(
      out,
      "\n## Verdict: what the service answers, test episodes pooled over "
      "splits\n\n",
      absl::StrFormat(
          "The answer wentwrongd gives with the same options: the %s of the "
          "verdicts of %s; %s; a detected anomaly no engine is confident of "
          "(below %.2f) is UNKNOWN, never right. At detection: the answer on "
          "the steps up to the first detection (an episode in which nothing "
          "was detected counts as answered safe).\n\n",
          ConsensusRuleName(v.options.rule), absl::StrJoin(v.engines, ", "),
          !v.nominal_detector ? "no detector was trained"
          : !v.options.require_detection
              ? "the answer is not gated by detection"
          : v.options.engines_detect
              ? "an episode in which nothing was detected, by the detector "
                "or by most engines, is safe"
              : "an episode in which nothing was detected is safe",
          v.options.unknown_confidence),
      "| answer | anomalous episodes | every episode | safe episodes | "
      "onset error mean s | median s |\n|---|---|---|---|---|---|\n");
  const auto row = [&](const char* name, const AnswerFigures& f) {
    absl::StrAppend(
        out, "| ", name, " | ",
        Fraction(f.anomalous_accuracy, f.anomalous_right, f.anomalous), " | ",
        Fraction(f.accuracy, f.right, f.episodes), " | ",
        Fraction(f.safe_accuracy, f.safe_right, f.safe), " | ",
        absl::StrFormat("%.2f | %.2f |\n", f.onset_error_mean_s,
                        f.onset_error_median_s));
  };
  row("at End", v.at_end);
  if (v.nominal_detector) row("at first detection", v.at_detection);
  for (const auto& [name, f] : v.at_end_by_gate) {
    row(absl::StrCat("at End, gate: ", name).c_str(), f);
  }
  const std::vector<std::string> labels = AnswerLabels(classes);
  absl::StrAppend(out, "\nAt End, gold (rows) against the answer:\n\n",
                  "| gold \\ answer | ", absl::StrJoin(labels, " | "),
                  " |\n|---|");
  for (size_t i = 0; i < labels.size(); ++i) out->append("---|");
  out->append("\n");
  const ConfusionMatrix& m = v.at_end.confusion;
  for (int g = 0; g < m.size(); ++g) {
    if (m.RowTotal(g) == 0) continue;
    absl::StrAppend(out, "| ", labels[g], " |");
    for (int p = 0; p < m.size(); ++p)
      absl::StrAppend(out, " ", m.at(g, p), " |");
    out->append("\n");
  }
}

}  // namespace wentwrong::eval::report_internal
