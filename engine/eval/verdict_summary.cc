#include "engine/eval/verdict_summary.h"

#include <cmath>
#include <tuple>

namespace wentwrong::eval {
namespace {

double Rate(int n, int d) { return d > 0 ? static_cast<double>(n) / d : 0.0; }

}  // namespace

const char* ConsensusRuleName(ConsensusRule rule) {
  switch (rule) {
    case ConsensusRule::kMajority:
      return "majority";
    case ConsensusRule::kWeighted:
      return "weighted";
  }
  return "unknown";
}

AnswerFigures SummariseAnswers(const std::vector<EpisodeAnswerRecord>& records,
                               int num_classes, bool at_detection) {
  AnswerFigures f;
  f.confusion = ConfusionMatrix(num_classes + 1);
  std::vector<double> errors;
  for (const EpisodeAnswerRecord& r : records) {
    // Nothing detected: nothing was said at detection, which is a safe
    // answer.
    EpisodeAnswer answer = r.at_end;
    std::optional<double> onset_t = r.at_end_onset_t;
    if (at_detection) {
      answer = r.at_detection.value_or(EpisodeAnswer{kSafeClass, -1});
      onset_t = r.at_detection_onset_t;
    }
    const int column =
        answer.cause == kUnknownClass ? num_classes : answer.cause;
    if (r.gold >= 0 && r.gold < num_classes && column >= 0 &&
        column <= num_classes) {
      (void)f.confusion.Add(r.gold, column);
    }
    const bool right = answer.cause == r.gold;
    ++f.episodes;
    f.right += right;
    if (r.gold == kSafeClass) {
      ++f.safe;
      f.safe_right += right;
      continue;
    }
    ++f.anomalous;
    f.anomalous_right += right;
    if (right && onset_t.has_value() && r.onset_t.has_value()) {
      errors.push_back(std::abs(*onset_t - *r.onset_t));
    }
  }
  f.accuracy = Rate(f.right, f.episodes);
  f.anomalous_accuracy = Rate(f.anomalous_right, f.anomalous);
  f.safe_accuracy = Rate(f.safe_right, f.safe);
  f.onset_errors = static_cast<int>(errors.size());
  std::tie(f.onset_error_mean_s, f.onset_error_median_s) =
      MeanMedian(std::move(errors));
  return f;
}

}  // namespace wentwrong::eval
