// The detector's training flags, shared by `wentwrong train --detector` and
// `wentwrong eval` so that both spell and document them alike.
#pragma once

#include <cstdint>

#include "common/flags.h"
#include "engine/detect/detector.h"

namespace wentwrong::cli {

struct DetectorFlags {
  int64_t window = detect::DetectorTrainOptions{}.window;
  int64_t states = detect::DetectorTrainOptions{}.states;
  double false_alarm_rate = detect::DetectorTrainOptions{}.false_alarm_rate;

  // Registers --detector-window, --detector-states and
  // --detector-false-alarm-rate, with these fields' values as defaults.
  void Add(FlagSet& flags);
  // Copies the values into `options` (the others are left as they are;
  // TrainDetector validates them).
  void ApplyTo(detect::DetectorTrainOptions* options) const;
};

}  // namespace wentwrong::cli
