// Internals of the nominal detector shared by training, loading and the
// tests: the per-action models, the windowed scorer and the bundle layout.
// Not a contract between modules; use detector.h.
#pragma once

#include <array>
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

// The trained detector: one HMM per action type (an action that shares
// action 0's model holds a copy of it) and the raw threshold of each.
struct DetectorModel {
  std::vector<hmm::EmissionKind> kinds;
  std::vector<hmm::HmmModel> models;  // kNumActionTypes entries
  std::array<double, kNumActionTypes> threshold{};
  std::array<bool, kNumActionTypes> shared{};  // uses action 0's model
  int window = 5;
};

// ActionType value -> model index; out-of-range values count as 0.
inline int ClampAction(int action) {
  return action >= 0 && action < kNumActionTypes ? action : 0;
}

// The emission kind of every feature of `schema`: continuous features are
// Gaussian; a run of two or more indicators of one group is categorical
// (the encoders set exactly one member of a group per step); a lone
// indicator is Bernoulli.
std::vector<hmm::EmissionKind> KindsFromSchema(const v1::FeatureSchema& schema);

// One episode's windowed score. The filter runs the current action's model;
// when the action changes it restarts from that model's initial
// distribution, and the window of per-step log predictive likelihoods keeps
// running across the change. Raw score: minus the window's mean.
class WindowScorer {
 public:
  explicit WindowScorer(const DetectorModel& model);
  // Consumes x_t under `action` and returns the raw score. O(S^2 + S F).
  double Step(const float* x, int action);

 private:
  const DetectorModel& model_;
  hmm::HmmModel::Filter filter_;
  int action_ = -1;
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
