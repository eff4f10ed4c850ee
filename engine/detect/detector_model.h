// Internals of the nominal detector shared by training, loading and the
// tests: the per-action models, the windowed scorer and the bundle layout.
// Not a contract between modules; use detector.h.
#pragma once

#include <algorithm>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "engine/detect/detector.h"
#include "engine/identify/hmm/hmm_model.h"
#include "wentwrong/v1/model.pb.h"

namespace wentwrong::detect::internal {

// The longest window a bundle may ask for (the state keeps it in memory).
inline constexpr int kMaxWindow = 10000;
// A step's log predictive likelihood is clamped below at this value, so that
// one absurd reading cannot swamp the window's sum with rounding error.
inline constexpr double kMinStepLogLikelihood = -1e6;
// The most threshold bins per context a bundle may hold.
inline constexpr int kMaxBins = 100;

// The trained detector: one HMM per context (a context that shares context
// 0's model holds a copy of it) and the raw threshold of each.
//
// The contexts of a step: with `context_features` empty, its action type
// (kNumActionTypes contexts, 0 = none or any action); otherwise context 0
// (no indicator set) and 1 + k when indicator context_features[k] of x is
// set (the one-hot indicators of a generic data set's categorical context
// column, such as a phase tag).
struct DetectorModel {
  std::vector<hmm::EmissionKind> kinds;
  std::vector<hmm::HmmModel> models;  // one per context
  // The thresholds follow a context through its first steps: a step k
  // steps after its context began (k = 0 at the change) is in bin
  // min(k / window, bins - 1), and its threshold is threshold[context *
  // bins + bin]. With bins = 1, one threshold per context.
  std::vector<double> threshold;
  int bins = 1;
  std::vector<bool> shared;           // uses context 0's model
  std::vector<int> context_features;  // feature indices; empty: actions
  int window = 5;

  int num_contexts() const { return static_cast<int>(models.size()); }
  // The index into `threshold` of a step `steps_in_context` steps after
  // its context began.
  int Slot(int context, int steps_in_context) const {
    return context * bins + std::min(steps_in_context / window, bins - 1);
  }
  // The context of a step with features x while `action` runs.
  int ContextOf(const float* x, int action) const {
    if (context_features.empty()) return ClampAction(action);
    for (size_t k = 0; k < context_features.size(); ++k) {
      if (x[context_features[k]] > 0.5f) return static_cast<int>(k) + 1;
    }
    return 0;
  }
  // ActionType value -> context; out-of-range values count as 0.
  static int ClampAction(int action) {
    return action >= 0 && action < kNumActionTypes ? action : 0;
  }
};

// ActionType value -> model index; out-of-range values count as 0.
inline int ClampAction(int action) {
  return DetectorModel::ClampAction(action);
}

// The feature indices of the one-hot indicators of categorical column
// `column` in `schema` (empty when the schema has none).
std::vector<int> ContextFeatures(const v1::FeatureSchema& schema,
                                 const std::string& column);

// The emission kind of every feature of `schema`: continuous features are
// Gaussian; a run of two or more indicators of one group is categorical
// (the encoders set exactly one member of a group per step); a lone
// indicator is Bernoulli.
std::vector<hmm::EmissionKind> KindsFromSchema(const v1::FeatureSchema& schema);

// One episode's windowed score. The filter runs the current context's model;
// when the context changes it restarts from that model's initial
// distribution, and the window of per-step log predictive likelihoods keeps
// running across the change. Raw score: minus the window's mean.
class WindowScorer {
 public:
  explicit WindowScorer(const DetectorModel& model);
  // Consumes x_t in `context` (a model index) and returns the raw score.
  // O(S^2 + S F).
  double Step(const float* x, int context);
  // Steps since the current context began, before the last Step (0 on
  // the step that changed it).
  int steps_in_context() const { return in_context_; }

 private:
  const DetectorModel& model_;
  hmm::HmmModel::Filter filter_;
  int action_ = -1;
  int in_context_ = 0;
  std::vector<double> ring_;  // the last `window` step log-likelihoods
  int filled_ = 0;
  int next_ = 0;
  double sum_ = 0;
};

// Writes the model's tensors and hyper-parameters into `bundle` (see
// detector_bundle.cc for the layout).
void WriteDetectorModel(const DetectorModel& model, v1::ModelBundle* bundle);

// Reads and validates them; InvalidArgument naming the parameter.
[[nodiscard]] absl::StatusOr<DetectorModel> ReadDetectorModel(
    const v1::ModelBundle& bundle);

}  // namespace wentwrong::detect::internal
