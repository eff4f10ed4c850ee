#include "clients/cli/detector_flags.h"

namespace wentwrong::cli {

void DetectorFlags::Add(FlagSet& flags) {
  flags.AddInt("detector-window", &window,
               "steps in the detector's windowed log-likelihood");
  flags.AddInt("detector-states", &states,
               "hidden states of each action's nominal HMM (1..4)");
  flags.AddDouble("detector-false-alarm-rate", &false_alarm_rate,
                  "target fraction of safe training steps that fire; sets "
                  "the thresholds");
}

void DetectorFlags::ApplyTo(detect::DetectorTrainOptions* options) const {
  options->window = static_cast<int>(window);
  options->states = static_cast<int>(states);
  options->false_alarm_rate = false_alarm_rate;
}

}  // namespace wentwrong::cli
