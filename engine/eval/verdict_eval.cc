// SummariseVerdict (protocol.h): the service's rule applied to the engines'
// verdicts and the detection of every test episode.
#include "absl/strings/str_cat.h"
#include "engine/core/status_macros.h"
#include "engine/eval/detection.h"
#include "engine/eval/protocol.h"

namespace wentwrong::eval {
namespace {

// The time of step `step` of `e` (none for -1 or a step out of range).
std::optional<double> StepTime(const Episode& e, int step) {
  if (step < 0 || step >= static_cast<int>(e.steps.size())) {
    return std::nullopt;
  }
  return e.steps[step].observation().t();
}

// The gates at_end_by_gate compares: name and options.
std::vector<std::pair<std::string, VerdictOptions>> Gates(
    const VerdictOptions& options) {
  std::vector<std::pair<std::string, VerdictOptions>> gates(3, {"", options});
  gates[0].first = "detector";
  gates[0].second.require_detection = true;
  gates[0].second.engines_detect = false;
  gates[1].first = "detector or engines";
  gates[1].second.require_detection = true;
  gates[1].second.engines_detect = true;
  gates[2].first = "none";
  gates[2].second.require_detection = false;
  return gates;
}

}  // namespace

absl::StatusOr<VerdictSummary> SummariseVerdict(
    const Dataset& dataset, const std::vector<Split>& splits,
    const std::vector<EngineSummary>& engines,
    const std::vector<std::vector<EpisodeDetection>>& detections,
    const VerdictOptions& options) {
  VerdictSummary summary;
  summary.options = options;
  summary.nominal_detector = !detections.empty();
  const int num_classes = dataset.info.classes_size();
  const std::string& safe = dataset.info.classes(0);
  for (const EngineSummary& e : engines) {
    summary.engines.push_back(e.engine);
    if (e.splits.size() != splits.size()) {
      return absl::InvalidArgumentError(
          absl::StrCat("engine ", e.engine, " has ", e.splits.size(),
                       " split outcomes for ", splits.size(), " splits"));
    }
  }
  if (summary.nominal_detector && detections.size() != splits.size()) {
    return absl::InvalidArgumentError("detections and splits differ");
  }
  const auto gates = Gates(options);
  std::vector<std::vector<EpisodeAnswerRecord>> by_gate(gates.size());
  for (size_t s = 0; s < splits.size(); ++s) {
    const std::vector<int>& test = splits[s].test;
    for (size_t i = 0; i < test.size(); ++i) {
      const Episode& episode = dataset.episodes[test[i]];
      std::vector<EngineVerdict> at_end;
      std::vector<EngineVerdict> at_detection;
      for (const EngineSummary& e : engines) {
        const std::vector<EpisodeVerdicts>& v = e.splits[s].verdicts;
        if (v.size() != test.size()) {
          return absl::InvalidArgumentError(absl::StrCat(
              "engine ", e.engine, ", split ", s + 1, ": ", v.size(),
              " verdicts for ", test.size(), " test episodes"));
        }
        at_end.push_back(v[i].at_end);
        if (v[i].at_detection.has_value()) {
          at_detection.push_back(*v[i].at_detection);
        }
      }
      EpisodeAnswerRecord& r = summary.episodes.emplace_back();
      r.split = static_cast<int>(s);
      r.id = episode.info.id();
      Labels gold_labels;
      for (const v1::EpisodeStep& step : episode.steps) {
        gold_labels.push_back(ClassIndex(dataset.info, step.label()));
      }
      r.gold = GoldCause(dataset, episode, gold_labels, num_classes);
      r.onset_t = LabelledOnsetTime(episode, safe);
      if (summary.nominal_detector) {
        if (detections[s].size() != test.size()) {
          return absl::InvalidArgumentError(
              absl::StrCat("split ", s + 1, ": ", detections[s].size(),
                           " detections for ", test.size(), " episodes"));
        }
        r.detection_step = detections[s][i].first_step;
        if (r.detection_step.has_value()) {
          r.detection_t = StepTime(episode, *r.detection_step);
        }
      }
      r.at_end = DecideAnswer(at_end, r.detection_step,
                              summary.nominal_detector, options);
      r.at_end_onset_t = StepTime(episode, r.at_end.onset_step);
      for (size_t g = 0; g < gates.size(); ++g) {
        EpisodeAnswerRecord& gated = by_gate[g].emplace_back(r);
        gated.at_end = DecideAnswer(at_end, r.detection_step,
                                    summary.nominal_detector, gates[g].second);
        gated.at_end_onset_t = StepTime(episode, gated.at_end.onset_step);
      }
      if (r.detection_step.has_value() &&
          at_detection.size() == engines.size()) {
        r.at_detection =
            DecideAnswer(at_detection, r.detection_step, true, options);
        r.at_detection_onset_t = StepTime(episode, r.at_detection->onset_step);
        ++summary.detected;
      }
    }
  }
  summary.at_end = SummariseAnswers(summary.episodes, num_classes, false);
  summary.at_detection = SummariseAnswers(summary.episodes, num_classes, true);
  if (summary.nominal_detector) {
    for (size_t g = 0; g < gates.size(); ++g) {
      summary.at_end_by_gate.emplace_back(
          gates[g].first, SummariseAnswers(by_gate[g], num_classes, false));
    }
  }
  return summary;
}

}  // namespace wentwrong::eval
