// The HMM engine's hyper-parameters: parsed from TrainOptions.params
// (--param key=value) and recorded in the bundle's hyperparameters.
#pragma once

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "engine/identify/hmm/hmm_model.h"
#include "engine/identify/registry.h"
#include "wentwrong/v1/model.pb.h"

namespace wentwrong::hmm {

struct HmmParams {
  // Baum-Welch iterations after the fit from the labelled steps (0: keep the
  // labelled fit). A few: Baum-Welch moves the anomaly state towards where
  // the data change, away from the annotated onsets (docs/engines.md).
  int iterations = 3;
  // Baum-Welch stops for a class model once an iteration raises its
  // log-likelihood by less than this many nats per training step.
  double tolerance = 1e-4;
  // Floors of the estimates (see FitOptions): Gaussian variance (default
  // 0.1 here: with features scaled to unit variance, a near-constant feature
  // must not dominate the likelihood), initial and transition probabilities
  // (1e-6), Bernoulli p within [floor, 1 - floor] (1e-3).
  FitOptions fit = {.variance_floor = 0.1};
  // A model of safe behaviour competes with the class models; when it
  // explains an episode best, every step is safe. 0: none; 1: one state
  // fitted on every SAFE step; 2: two states (both safe) fitted with
  // Baum-Welch on the safe episodes, as flexible as a class model (falls
  // back to 1 without safe episodes).
  int safe_model = 2;
  // 1: columns whose training values are all exactly 0 or 1 get Bernoulli
  // emissions; 0: every column is Gaussian.
  bool detect_indicators = true;
  // 1: runs of indicator columns of which exactly one is 1 at every training
  // step (one-hot groups) get one categorical emission each; 0: one
  // Bernoulli per indicator.
  bool categorical_groups = true;
};

// HmmParams from `params`; InvalidArgument naming an unknown key or a bad
// value (non-numeric, out of range).
[[nodiscard]] absl::StatusOr<HmmParams> ParseHmmParams(const ParamMap& params);

// One line per key: "key (default): meaning".
std::vector<std::string> HmmParamsHelp();

// Writes every hyper-parameter into bundle->hyperparameters.
void RecordHmmParams(const HmmParams& params, v1::ModelBundle* bundle);

}  // namespace wentwrong::hmm
