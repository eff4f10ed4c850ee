// Training of the HMM engine: a labelled fit of every class model, refined
// with Baum-Welch (docs/engines.md, section HMM).
#pragma once

#include <vector>

#include "absl/status/statusor.h"
#include "engine/identify/hmm/hmm_model.h"
#include "engine/identify/registry.h"

namespace wentwrong::hmm {

// Trains the set on `data`: class k's model on the episodes whose cause
// (the anomaly class with most steps) is k, initialised from their labels
// (SAFE steps -> state 0, anomalous steps -> state 1) and refined with
// Baum-Welch; the safe-only model (param safe_model) on every SAFE step.
// Reports every Baum-Welch iteration through options.progress. The bundle
// has engine "hmm", the classes, the parameters and the hyper-parameters.
// InvalidArgument for a bad parameter or an inconsistent data set (naming
// the sequence and step), or when no sequence has an anomaly.
[[nodiscard]] absl::StatusOr<TrainResult> TrainHmm(const TrainingSet& data,
                                                   const TrainOptions& options);

// One kind per column: Bernoulli if `detect_indicators` and every training
// value of the column is exactly 0 or 1, else Gaussian. With
// `detect_groups`, a run of two or more consecutive Bernoulli columns of
// which exactly one is 1 at every training step (a one-hot group) becomes a
// categorical group (the smallest such run, scanning from the left).
std::vector<EmissionKind> DetectKinds(const TrainingSet& data,
                                      bool detect_indicators,
                                      bool detect_groups);

}  // namespace wentwrong::hmm
