// crf-arow: online training of the CRF with AROW, adaptive regularisation of
// weight vectors (Crammer, Kulesza and Dredze 2009), in the structured form
// CRFsuite uses. Every weight w_j has a confidence, the diagonal variance
// S_j. For each training sequence, in a shuffled order each epoch:
//   z = Viterbi labelling under w;  d = Hamming distance(gold, z)
//   if d > 0:
//     D = phi(x, gold) - phi(x, z)      (sparse)
//     m = w . D,  v = sum_j S_j D_j^2,  beta = 1 / (v + r),
//     alpha = max(0, d - m) * beta
//     w_j += alpha S_j D_j,  S_j -= beta S_j^2 D_j^2
// (the paper's update of the diagonal; options.inverse_variance_update
// selects CRFsuite's form, 1 / S_j += D_j^2 / r, instead).
#pragma once

#include <cstdint>
#include <random>
#include <vector>

#include "absl/status/statusor.h"
#include "engine/identify/crf/crf_features.h"
#include "engine/identify/crf/crf_model.h"
#include "engine/identify/registry.h"
#include "wentwrong/v1/model.pb.h"

namespace wentwrong::crf {

struct ArowOptions {
  // Initial variance S_j of every weight (> 0). Default 1, CRFsuite's.
  double variance = 1.0;
  // Regularisation r (> 0): larger makes smaller, more careful updates.
  // Default 1, CRFsuite's "gamma".
  double gamma = 1.0;
  // Passes over the training set (>= 1). Default 100, CRFsuite's.
  int epochs = 100;
  // Visit the sequences in a new random order each epoch. Default true.
  bool shuffle = true;
  // Seed of the shuffling. Default 1.
  uint64_t seed = 1;
  // false: S_j -= beta S_j^2 D_j^2 (Crammer et al.'s update, diagonal);
  // true: 1 / S_j += D_j^2 / r (CRFsuite's). Default false.
  bool inverse_variance_update = false;
};

struct ArowEpoch {
  int64_t steps = 0;
  int64_t errors = 0;  // steps whose Viterbi label was wrong before updating
  int64_t updates = 0;
  std::vector<int64_t> confusion;  // gold * L + predicted, before updating
};

// The trainer's state, for callers that run epochs one by one (TrainArow
// below runs them all). `data` must outlive the trainer; Epoch allocates
// nothing.
class ArowTrainer {
 public:
  ArowTrainer(const AttributeSequences& data, const ArowOptions& options);
  // Starts from `weights` (CrfShape layout for data's labels and
  // attributes) instead of 0, every variance options.variance: an
  // online update of a trained model.
  ArowTrainer(const AttributeSequences& data, const ArowOptions& options,
              std::vector<double> weights);
  ArowTrainer(const ArowTrainer&) = delete;
  ArowTrainer& operator=(const ArowTrainer&) = delete;

  // One pass over every sequence; returns its statistics.
  const ArowEpoch& Epoch();
  const std::vector<double>& weights() const { return w_; }

 private:
  void Update(int s, int64_t hamming);
  void Add(size_t k, double v);

  const AttributeSequences& data_;
  const ArowOptions options_;
  const CrfShape shape_;
  std::vector<double> w_;
  std::vector<double> variance_;
  std::vector<double> delta_;    // D, zero outside touched_
  std::vector<uint8_t> marked_;  // k is in touched_
  std::vector<int32_t> touched_;
  std::vector<int32_t> order_;
  std::vector<int32_t> viterbi_;
  Workspace ws_;
  std::mt19937_64 rng_;
  ArowEpoch epoch_;
};

// Runs options.epochs epochs from w = 0 and returns the weights (CrfShape
// layout). After each epoch calls `progress` (may be empty) and appends to
// `curve` (may be null): loss is the fraction of training steps labelled
// wrongly during the epoch, f1 their macro F-score. InvalidArgument for
// options out of range or no training steps.
[[nodiscard]] absl::StatusOr<std::vector<double>> TrainArow(
    const AttributeSequences& data, const ArowOptions& options,
    const ProgressFn& progress, std::vector<TrainProgress>* curve);

// Online adaptation of a trained crf-arow bundle to one labelled sequence
// (an operator's correction): AROW passes over `sequence` (encoded with the
// bundle's schema, labels its class indices) from the bundle's weights,
// each weight's variance options.variance, until its Viterbi labelling is
// the gold one or after `max_passes` passes. Returns the bundle with the
// new weights (schema, classes, hyper-parameters and provenance kept) and,
// in *passes and *remaining, the passes run and the steps labelled wrongly
// at the start of the last one (0: the sequence is labelled as given).
// InvalidArgument for a bundle that is not a CRF, a sequence of the wrong width
// or labels, or options out of range.
[[nodiscard]] absl::StatusOr<v1::ModelBundle> AdaptArowBundle(
    const v1::ModelBundle& bundle, const LabelledSequence& sequence,
    const ArowOptions& options, int max_passes, int* passes,
    int64_t* remaining);

}  // namespace wentwrong::crf
