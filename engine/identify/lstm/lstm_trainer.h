// Training of the LSTM classifier: Adam on the mean cross-entropy of every
// step, minibatches of whole episodes, gradient clipping by global norm, and
// data parallelism over a fixed split of each minibatch.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "engine/identify/lstm/lstm_params.h"
#include "engine/identify/registry.h"
#include "engine/identify/train_scores.h"

namespace wentwrong::lstm {

struct LstmTrainOptions {
  // Hidden units H of the LSTM layer.
  int hidden = 64;
  // Passes over the training episodes.
  int epochs = 500;
  // Adam's step size (the paper's 0.001) and moment decay rates and epsilon
  // (PyTorch's defaults).
  double learning_rate = 0.001;
  double beta1 = 0.9;
  double beta2 = 0.999;
  double epsilon = 1e-8;
  // The gradient's global L2 norm is clipped to this; 0 turns clipping off.
  double clip_norm = 5;
  // Episodes per Adam update; the loss is the mean cross-entropy over all
  // their steps. 4 (24 updates per epoch on 96 episodes) matched training one
  // episode at a time in held-out F-score on the simulated data set, at the
  // cost of larger batches (docs/performance.md).
  int batch = 4;
  // Episodes one worker steps in lockstep. A minibatch is split into
  // ceil(batch / lanes) slices whose gradients are summed in slice order, so
  // the result does not depend on `threads`. 2: two slices of the default
  // minibatch, one per core.
  int lanes = 2;
  // Weigh each class's steps by N / (C * N_c) (N steps, N_c of class c) in
  // the cross-entropy; off by default, as in the paper.
  bool class_weighted = false;
  // Seeds the initialisation U(-1/sqrt(H), 1/sqrt(H)) (PyTorch's) and the
  // episode order of every epoch.
  uint64_t seed = 1;
  // Worker threads (>= 1).
  int threads = 2;
  // Called after every epoch; may be empty.
  ProgressFn progress;
  // If set, training starts from these parameters (of shape num_features x
  // hidden x classes) instead of the seeded initialisation, e.g. to refine a
  // model. Not owned; must outlive the call.
  const LstmParams<float>* initial = nullptr;
};

// One line per key of ParseLstmParams: "key (default): meaning".
std::vector<std::string> LstmParamsHelp();

// Applies --param keys (hidden, epochs, lr, clip, batch, lanes, weighted)
// and the generic seed, threads and progress of `options` to the defaults.
// InvalidArgument naming the key for an unknown key or a bad value.
[[nodiscard]] absl::StatusOr<LstmTrainOptions> ParseLstmParams(
    const TrainOptions& options);

struct TrainedLstm {
  LstmParams<float> params;
  std::vector<TrainProgress> curve;
};

// Trains on `data`. InvalidArgument naming the episode for an inconsistent
// training set (no episodes, fewer than two classes, a sequence of the wrong
// width, an empty sequence, a label out of range, a non-finite feature),
// options out of range, or initial parameters of another shape;
// ResourceExhausted if the workspaces (longest episode x lanes rows per
// slice) do not fit in memory.
[[nodiscard]] absl::StatusOr<TrainedLstm> TrainLstm(
    const TrainingSet& data, const LstmTrainOptions& options);

// MacroF1 of a confusion matrix lives in engine/identify/train_scores.h.
using ::wentwrong::MacroF1;

}  // namespace wentwrong::lstm
