// The episode's verdict from its per-step labels: majority vote over the
// anomaly classes, as in the paper, and the onset of the cause.
#pragma once

#include <vector>

#include "engine/core/types.h"

namespace wentwrong {

struct VoteOptions {
  // An anomaly class wins only with at least this many steps; below it the
  // episode is safe (a stray step or two must not condemn a safe episode).
  int min_anomaly_steps = 3;
  // A run of the cause counts as sustained from this many consecutive steps.
  int sustained_run = 3;
};

struct Vote {
  int cause = kSafeClass;  // the winning class; kSafeClass if none wins
  std::vector<int> votes;  // steps per class, safe included
  int onset_step = -1;     // first step of the cause's onset run; -1: safe
};

// The cause is the anomaly class (index >= 1) with most steps in `labels`.
// Ties go to the class whose first sustained run starts earliest (a class
// with a sustained run before one without), then to the
// lower index. If the winner has fewer than min_anomaly_steps steps, or there
// are no anomaly steps, the cause is kSafeClass with onset -1. The onset is
// the first step of the first sustained run of the cause, or of its first
// step when it never runs that long. Labels outside [0, num_classes) are
// ignored.
Vote MajorityVote(const Labels& labels, int num_classes,
                  const VoteOptions& options = {});

}  // namespace wentwrong
