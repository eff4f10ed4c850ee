// Off-the-shelf episode classifiers beside the engines: each episode
// becomes one fixed-size vector (a summary of its series), and OpenCV's
// normal Bayes classifier and random trees learn the episode's cause from
// the training episodes of a split. Not engines: they see a whole episode at
// once and do not stream. They show whether the streaming engines add
// anything on a data set (docs/evaluation.md, "Baselines").
#pragma once

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "engine/data/dataset.h"
#include "engine/eval/metrics.h"

namespace wentwrong::eval {

struct BaselineOptions {
  // Whether eval trains the baselines (default on; they cost well under a
  // second a split).
  bool enabled = true;
  // Points each feature's series is resampled to (linear interpolation over
  // the steps) beside its summary statistics. Default 16: enough for the
  // shape of a short run (a rise, a plateau, a fall) while keeping the
  // vector small against the few episodes a data set has.
  int points = 16;
  // Trees of the random-trees baseline. Default 100 (as the forest engine).
  int trees = 100;
};

// The names of the baselines, in report order.
inline constexpr const char* kBaselineNames[] = {"normal-bayes",
                                                 "random-trees"};

// What every baseline did on one split's test episodes: the case confusion
// over every test episode and over the anomalous ones.
struct BaselineOutcome {
  std::string name;
  ConfusionMatrix cases;
  ConfusionMatrix cases_all;
};

// The episode vector of `x` (T x F encoded steps, T >= 1): per feature its
// mean, standard deviation, minimum, maximum, first and last value, then
// its series resampled to `points` values. Exposed for tests.
std::vector<float> EpisodeVector(const FeatureMatrix& x, int points);

// Trains every baseline on dataset.episodes[train] and scores it on
// dataset.episodes[test]. The features are the plain generic/v1 (or
// manipulation/v1) encoding fitted on the training episodes, so that the
// baselines do not profit from the engines' window statistics. `gold[i]` is
// the gold cause of test episode i and `train_gold[i]` that of training
// episode i. InvalidArgument for bad options, Internal when OpenCV fails.
[[nodiscard]] absl::StatusOr<std::vector<BaselineOutcome>> RunBaselines(
    const Dataset& dataset, const std::vector<int>& train,
    const std::vector<int>& train_gold, const std::vector<int>& test,
    const std::vector<int>& gold, const BaselineOptions& options);

}  // namespace wentwrong::eval
