// crf-lbfgs: the CRF's weights minimise the L2-regularised negative
// log-likelihood (crf_objective.h) with L-BFGS (Nocedal 1980; Liu and
// Nocedal 1989) as liblbfgs implements it, from w = 0.
#pragma once

#include <vector>

#include "absl/status/statusor.h"
#include "engine/identify/crf/crf_features.h"
#include "engine/identify/registry.h"

namespace wentwrong::crf {

struct LbfgsOptions {
  // L2 coefficient of the objective (>= 0). Default 1, CRFsuite's.
  double c2 = 1.0;
  // Most L-BFGS iterations (>= 1). Default 500.
  int max_iterations = 500;
  // Stop when ||grad|| < epsilon * max(1, ||w||) (> 0). Default 1e-5.
  double epsilon = 1e-5;
  // Stop when the objective fell by less than a fraction `delta` over the
  // last `past` iterations (past 0: no such test). Defaults 10 and 1e-5,
  // CRFsuite's "period" and "delta".
  int past = 10;
  double delta = 1e-5;
  // Corrections kept for the inverse Hessian (>= 1). Default 6.
  int memories = 6;
  // Most objective evaluations in one line search (>= 1). Default 20.
  int max_linesearch = 20;
  // Threads for the objective (>= 1). Default 1.
  int threads = 1;
};

// Trains on `data` and returns the weight vector (CrfShape layout). Calls
// `progress` (may be empty) and appends to `curve` (may be null) after every
// iteration: loss is the objective per training step, f1 the macro F-score of
// the training steps decoded by their marginals. Running out of iterations or
// a line search that cannot improve further ends training normally with the
// best point so far; InvalidArgument for options liblbfgs refuses, Internal
// for its other failures.
[[nodiscard]] absl::StatusOr<std::vector<double>> TrainLbfgs(
    const AttributeSequences& data, const LbfgsOptions& options,
    const ProgressFn& progress, std::vector<TrainProgress>* curve);

}  // namespace wentwrong::crf
