// The episode's cause from the engines' verdicts: a vote weighted by how
// well each engine did on validation episodes it was not trained on, or the
// plain majority (docs/engines.md, "Consensus").
#pragma once

#include <vector>

namespace wentwrong {

struct ConsensusOptions {
  // true (default): each engine's vote counts its weight; false: every vote
  // counts 1 (the plain majority).
  bool weighted = true;
};

// The weight of an engine whose episode verdicts were right on `right` of
// `total` validation episodes with `num_classes` classes: the log-odds
// weight of a weighted majority vote, which is the optimal weight for
// independent voters of accuracy p among K classes (Nitzan & Paroush 1982;
// Kuncheva, "Combining Pattern Classifiers", 2004, sec. 4.3):
//   p = (right + 1) / (total + 2)      (Laplace's rule: never 0 or 1)
//   w = max(0, ln(p (K - 1) / (1 - p)))
// An engine no better than guessing among K classes (p <= 1/K) gets 0.
// total = 0 (not validated) gives weight 1.
double ConsensusWeight(int right, int total, int num_classes);

// The winning cause of `causes` (one per engine, each in [0, num_classes))
// with `weights` (one per engine, >= 0; ignored unless options.weighted):
// the class with the largest total weight. Ties go to the cause of the
// heaviest engine among the tied, then to the earliest engine. When every
// weight is 0 the weights are ignored. -1 when there are no engines.
int ConsensusCause(const std::vector<int>& causes,
                   const std::vector<double>& weights, int num_classes,
                   const ConsensusOptions& options = {});

}  // namespace wentwrong
