// The forest engine's hyper-parameters (--param key=value), with the reason
// for each default (docs/engines.md, "Forest").
#pragma once

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "engine/identify/registry.h"
#include "wentwrong/v1/model.pb.h"

namespace wentwrong::forest {

struct ForestParams {
  // Trees in the forest. 100: the step probabilities are vote shares in
  // steps of 0.01, and past about a hundred trees a forest's accuracy
  // changes little (Oshiro et al. 2012) while its size and step cost grow
  // linearly.
  int trees = 100;
  // Deepest split. 12: deep enough for 4,096 leaves, far more than the
  // regimes of one robot task, while bounding the bundle (at most 8,191
  // nodes a tree) and the step cost (12 comparisons a tree).
  int max_depth = 12;
  // A node with fewer training steps is a leaf. 5: close to fully grown
  // trees, as Breiman's forests are, without leaves of single noisy steps.
  int min_samples = 5;
  // Features tried at each split; 0 takes sqrt(features), Breiman's choice
  // for classification.
  int active_vars = 0;
  // Most training steps used; more are subsampled with an even stride. 60,000
  // steps of about 70 features train 100 trees in tens of seconds.
  int max_steps = 60000;
  // 1: each class weighted by the inverse of its share of the training
  // steps (OpenCV's priors), so that a rare anomaly class is not outvoted by
  // SAFE steps; 0 (default): the steps as they come, which keeps the vote
  // shares calibrated to the data.
  bool balanced = false;
};

// ForestParams from `params`; InvalidArgument naming an unknown key or a
// bad value.
[[nodiscard]] absl::StatusOr<ForestParams> ParseForestParams(
    const ParamMap& params);

// One line per key: "key (default): meaning".
std::vector<std::string> ForestParamsHelp();

// Writes every hyper-parameter into bundle->hyperparameters.
void RecordForestParams(const ForestParams& params, v1::ModelBundle* bundle);

}  // namespace wentwrong::forest
