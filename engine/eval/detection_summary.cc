#include "engine/eval/detection_summary.h"

#include <algorithm>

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

DetectionFigures SummariseMethod(
    DetectionMethod method,
    const std::vector<std::vector<EpisodeDetection>>& splits,
    double early_tolerance_s) {
  DetectionFigures f;
  f.method = DetectionMethodName(method);
  std::vector<double> delays;
  for (const auto& split : splits) {
    for (const EpisodeDetection& e : split) {
      const MethodDetection& m = e.methods[static_cast<int>(method)];
      if (!e.onset_t.has_value()) {
        ++f.safe_episodes;
        f.safe_alarmed += m.first_t.has_value();
        continue;
      }
      ++f.anomalous_episodes;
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
  auto rate = [](int n, int d) {
    return d > 0 ? static_cast<double>(n) / d : 0.0;
  };
  f.detection_rate = rate(f.detected, f.anomalous_episodes);
  f.safe_false_alarm_rate = rate(f.safe_alarmed, f.safe_episodes);
  f.early_false_alarm_rate = rate(f.early, f.anomalous_episodes);
  if (!delays.empty()) {
    double sum = 0;
    for (double d : delays) sum += d;
    f.delay_mean_s = sum / static_cast<double>(delays.size());
    std::sort(delays.begin(), delays.end());
    const size_t n = delays.size();
    f.delay_median_s =
        n % 2 == 1 ? delays[n / 2] : (delays[n / 2 - 1] + delays[n / 2]) / 2;
  }
  return f;
}

}  // namespace wentwrong::eval
