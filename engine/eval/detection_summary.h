// Detection figures of an evaluation: for the nominal detector, the
// expectation rules and both combined, how many anomalous test episodes
// were detected, how long after the labelled onset, and how often they
// fired where nothing was wrong (docs/evaluation.md, section Detection).
#pragma once

#include <array>
#include <optional>
#include <string>
#include <vector>

namespace wentwrong::eval {

// The three detectors an evaluation scores, in report order.
enum class DetectionMethod { kNominal = 0, kRules = 1, kCombined = 2 };
inline constexpr int kNumDetectionMethods = 3;
// "nominal", "rules", "combined".
const char* DetectionMethodName(DetectionMethod method);

// What one detector did on one test episode (times in seconds, the
// observations' t).
struct MethodDetection {
  std::optional<double> first_t;        // the first detection
  std::optional<double> after_onset_t;  // the first at or after the onset
};

// What the detectors did on one test episode.
struct EpisodeDetection {
  std::string id;
  std::string cause;  // the manifest's cause
  // Set for anomalous episodes: the manifest's onset_t, else the time of
  // the first step not labelled safe.
  std::optional<double> onset_t;
  std::array<MethodDetection, kNumDetectionMethods> methods;
  // The step of the first detection of any method: where a session's
  // detection (and its identification at detection) comes.
  std::optional<int> first_step;
};

// One detector on the anomalous episodes of one cause.
struct CauseFigures {
  std::string cause;
  int episodes = 0;
  int detected = 0;           // at or after the onset
  double detection_rate = 0;  // detected / episodes
  double delay_mean_s = 0;    // over the detected episodes (0 when none)
  double delay_median_s = 0;
};

// One detector's figures, pooled over the splits.
struct DetectionFigures {
  std::string method;
  int anomalous_episodes = 0;
  int safe_episodes = 0;
  // Anomalous episodes with a detection at or after the onset.
  int detected = 0;
  double detection_rate = 0;  // detected / anomalous_episodes
  // Seconds from the onset to the first detection at or after it, over the
  // detected episodes (0 when none).
  double delay_mean_s = 0;
  double delay_median_s = 0;
  // Safe episodes with any detection.
  int safe_alarmed = 0;
  double safe_false_alarm_rate = 0;  // safe_alarmed / safe_episodes
  // Anomalous episodes with a detection more than early_tolerance_s before
  // the onset.
  int early = 0;
  double early_false_alarm_rate = 0;  // early / anomalous_episodes
  // The anomalous episodes by cause, causes in name order.
  std::vector<CauseFigures> by_cause;
};

struct DetectionSummary {
  double early_tolerance_s = 1.0;
  // The detector's settings, for the report: window, states,
  // false_alarm_rate and the rules' persistence.
  int window = 0;
  int states = 0;
  double false_alarm_rate = 0;
  int persistence = 0;
  double train_seconds = 0;               // mean over the splits
  std::vector<DetectionFigures> methods;  // kNumDetectionMethods, in order
};

// Pools the test episodes of every split. A rate with an empty denominator
// is 0.
DetectionFigures SummariseMethod(
    DetectionMethod method,
    const std::vector<std::vector<EpisodeDetection>>& splits,
    double early_tolerance_s);

}  // namespace wentwrong::eval
