#include "engine/eval/detection_summary.h"

#include <algorithm>
#include <map>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

#include "engine/eval/metrics.h"

namespace wentwrong::eval {

const char* DetectionMethodName(DetectionMethod method) {
  switch (method) {
    case DetectionMethod::kNominal:
      return "nominal";
    case DetectionMethod::kRules:
      return "rules";
    case DetectionMethod::kCombined:
      return "combined";
  }
  return "unknown";
}

namespace {

double Rate(int n, int d) { return d > 0 ? static_cast<double>(n) / d : 0.0; }

}  // namespace

DetectionFigures SummariseMethod(
    DetectionMethod method,
    const std::vector<std::vector<EpisodeDetection>>& splits,
    double early_tolerance_s) {
  DetectionFigures f;
  f.method = DetectionMethodName(method);
  std::vector<double> delays;
  std::map<std::string, std::pair<CauseFigures, std::vector<double>>> causes;
  for (const auto& split : splits) {
    for (const EpisodeDetection& e : split) {
      const MethodDetection& m = e.methods[static_cast<int>(method)];
      if (!e.onset_t.has_value()) {
        ++f.safe_episodes;
        f.safe_alarmed += m.first_t.has_value();
        continue;
      }
      ++f.anomalous_episodes;
      auto& [cause, cause_delays] = causes[e.cause];
      ++cause.episodes;
      if (m.after_onset_t.has_value()) {
        ++cause.detected;
        cause_delays.push_back(*m.after_onset_t - *e.onset_t);
      }
      if (m.first_t.has_value() &&
          *m.first_t < *e.onset_t - early_tolerance_s) {
        ++f.early;
      }
      if (m.after_onset_t.has_value()) {
        ++f.detected;
        delays.push_back(*m.after_onset_t - *e.onset_t);
      }
    }
  }
  f.detection_rate = Rate(f.detected, f.anomalous_episodes);
  f.safe_false_alarm_rate = Rate(f.safe_alarmed, f.safe_episodes);
  f.early_false_alarm_rate = Rate(f.early, f.anomalous_episodes);
  std::tie(f.delay_mean_s, f.delay_median_s) = MeanMedian(std::move(delays));
  for (auto& [name, entry] : causes) {
    CauseFigures& c = entry.first;
    c.cause = name;
    c.detection_rate = Rate(c.detected, c.episodes);
    std::tie(c.delay_mean_s, c.delay_median_s) = MeanMedian(entry.second);
    f.by_cause.push_back(c);
  }
  return f;
}

}  // namespace wentwrong::eval
