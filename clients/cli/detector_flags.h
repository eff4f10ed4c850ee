// The detector's training flags, shared by `wentwrong train --detector` and
// `wentwrong eval` so that both spell and document them alike.
#pragma once

#include <cstdint>
#include <string>

#include "common/flags.h"
#include "engine/detect/detector.h"

namespace wentwrong::cli {

struct DetectorFlags {
  int64_t window = detect::DetectorTrainOptions{}.window;
  int64_t states = detect::DetectorTrainOptions{}.states;
  double false_alarm_rate = detect::DetectorTrainOptions{}.false_alarm_rate;
  double run_false_alarm_rate =
      detect::DetectorTrainOptions{}.run_false_alarm_rate;
  std::string context_column = detect::DetectorTrainOptions{}.context_column;
  int64_t threshold_bins = detect::DetectorTrainOptions{}.threshold_bins;
  bool tune = detect::DetectorTrainOptions{}.tune;

  // Registers --detector-window, --detector-states,
  // --detector-false-alarm-rate, --detector-run-false-alarm-rate,
  // --detector-context, --detector-threshold-bins and --detector-tune,
  // with these fields' values as defaults.
  void Add(FlagSet& flags);
  // Copies the values into `options` (the others are left as they are;
  // TrainDetector validates them).
  void ApplyTo(detect::DetectorTrainOptions* options) const;
};

}  // namespace wentwrong::cli
