#include "engine/identify/vote.h"

namespace wentwrong {
namespace {

struct Onset {
  int step = -1;           // where the class's onset run starts
  bool sustained = false;  // whether that run is at least `run` long
};

// First step of the first run of `cls` at least `run` long, else its first
// step, else -1.
Onset OnsetOf(const Labels& labels, int cls, int run) {
  Onset onset;
  int start = -1;
  for (int t = 0; t < static_cast<int>(labels.size()); ++t) {
    if (labels[t] != cls) {
      start = -1;
      continue;
    }
    if (onset.step < 0) onset.step = t;
    if (start < 0) start = t;
    if (t - start + 1 >= run) return {start, true};
  }
  return onset;
}

// Orders tied classes: a sustained run beats none, then the earlier start.
bool EarlierOnset(const Onset& a, const Onset& b) {
  if (a.sustained != b.sustained) return a.sustained;
  return a.step < b.step;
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
  Onset best_onset;
  for (int cls = 1; cls < num_classes; ++cls) {
    if (vote.votes[cls] == 0) continue;
    const Onset onset = OnsetOf(labels, cls, run);
    const bool more = best < 0 || vote.votes[cls] > vote.votes[best];
    const bool tie_earlier = best >= 0 && vote.votes[cls] == vote.votes[best] &&
                             EarlierOnset(onset, best_onset);
    if (more || tie_earlier) {
      best = cls;
      best_onset = onset;
    }
  }
  if (best < 0 || vote.votes[best] < options.min_anomaly_steps) return vote;
  vote.cause = best;
  vote.onset_step = best_onset.step;
  return vote;
}

}  // namespace wentwrong
