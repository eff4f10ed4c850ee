#include "clients/cli/detector_flags.h"

namespace wentwrong::cli {

void DetectorFlags::Add(FlagSet& flags) {
  flags.AddInt("detector-window", &window,
               "steps in the detector's windowed log-likelihood");
  flags.AddInt("detector-states", &states,
               "hidden states of each action's nominal HMM (1..4)");
  flags.AddDouble("detector-false-alarm-rate", &false_alarm_rate,
                  "target fraction of safe training steps that fire; sets "
                  "the per-step thresholds");
  flags.AddDouble("detector-run-false-alarm-rate", &run_false_alarm_rate,
                  "target fraction of safe training runs with any step that "
                  "fires; moves the thresholds (0: off)");
  flags.AddString("detector-context", &context_column,
                  "generic data: the categorical column whose value selects "
                  "the nominal model (empty: the first; none: one model)");
  flags.AddInt("detector-threshold-bins", &threshold_bins,
               "thresholds per context, over its first steps in bins of "
               "the window (1: one per context)");
  flags.AddBool("detector-tune", &tune,
                "choose the detector's window, per-step rate and threshold "
                "bins on held-out training episodes (docs/detection.md)");
}

void DetectorFlags::ApplyTo(detect::DetectorTrainOptions* options) const {
  options->window = static_cast<int>(window);
  options->states = static_cast<int>(states);
  options->false_alarm_rate = false_alarm_rate;
  options->run_false_alarm_rate = run_false_alarm_rate;
  options->context_column = context_column;
  options->threshold_bins = static_cast<int>(threshold_bins);
  options->tune = tune;
}

}  // namespace wentwrong::cli
