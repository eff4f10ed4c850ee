#include "engine/identify/vote.h"

namespace wentwrong {
namespace {

// First step of the first run of `cls` at least `run` long, else its first
// step, else -1.
int OnsetOf(const Labels& labels, int cls, int run) {
  int first = -1;
  int start = -1;
  for (int t = 0; t < static_cast<int>(labels.size()); ++t) {
    if (labels[t] != cls) {
      start = -1;
      continue;
    }
    if (first < 0) first = t;
    if (start < 0) start = t;
    if (t - start + 1 >= run) return start;
  }
  return first;
}

}  // namespace

Vote MajorityVote(const Labels& labels, int num_classes,
                  const VoteOptions& options) {
  Vote vote;
  vote.votes.assign(num_classes > 0 ? num_classes : 0, 0);
  for (int label : labels) {
    if (label >= 0 && label < num_classes) ++vote.votes[label];
  }
  const int run = options.sustained_run > 0 ? options.sustained_run : 1;
  int best = -1;
  int best_onset = -1;
  for (int cls = 1; cls < num_classes; ++cls) {
    if (vote.votes[cls] == 0) continue;
    const int onset = OnsetOf(labels, cls, run);
    const bool more = best < 0 || vote.votes[cls] > vote.votes[best];
    const bool tie_earlier = best >= 0 && vote.votes[cls] == vote.votes[best] &&
                             onset < best_onset;
    if (more || tie_earlier) {
      best = cls;
      best_onset = onset;
    }
  }
  if (best < 0 || vote.votes[best] < options.min_anomaly_steps) return vote;
  vote.cause = best;
  vote.onset_step = best_onset;
  return vote;
}

}  // namespace wentwrong
