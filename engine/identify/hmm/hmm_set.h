// The HMM engine's models and how their verdicts combine: one two-state HMM
// per anomaly class (state 0 safe, state 1 that class's anomaly) and an
// optional model of safe behaviour (one or two states, all safe). Model m
// stands for class m; the safe model is model 0.
#pragma once

#include <optional>
#include <vector>

#include "absl/status/statusor.h"
#include "engine/core/types.h"
#include "engine/identify/engine.h"
#include "engine/identify/hmm/hmm_model.h"
#include "wentwrong/v1/model.pb.h"

namespace wentwrong::hmm {

class HmmSet {
 public:
  // models.size() is the number of classes (>= 2). models[0] is the safe
  // model (one or two states, all of them safe) or empty; models[k] (k >= 1) is
  // class k's two-state model, or empty when no training episode had that cause
  // (the class is then never chosen). At least one class model must be present
  // and every model must share `kinds`. InvalidArgument otherwise.
  [[nodiscard]] static absl::StatusOr<HmmSet> Create(
      std::vector<EmissionKind> kinds,
      std::vector<std::optional<HmmModel>> models);

  int num_classes() const { return static_cast<int>(models_.size()); }
  int num_features() const { return static_cast<int>(kinds_.size()); }
  const std::vector<EmissionKind>& kinds() const { return kinds_; }
  const std::vector<std::optional<HmmModel>>& models() const { return models_; }

  // Whole-history inference over x (T >= 1 rows of num_features() values;
  // non-finite values count as missing). The episode's model is the one with
  // the highest log-likelihood (ties: the lower index). Labels: all safe if
  // that is the safe model, else its Viterbi path with state 0 -> safe and
  // state 1 -> its class. Posteriors mix every model's smoothed state
  // posteriors with the model posterior (uniform prior):
  // P(y_t = k) = P(model k | x) P(state 1 at t | x, model k),
  // P(y_t = safe) = the rest. `log_likelihoods`, if given, receives each
  // model's log P(x) (-infinity for an absent model).
  Labelling Label(const FeatureMatrix& x,
                  std::vector<double>* log_likelihoods = nullptr) const;

  // Online forward filtering: one filter per model, and scratch space so
  // that a step allocates nothing.
  struct Filters {
    std::vector<HmmModel::Filter> models;
    std::vector<double> log_likelihood;  // scratch
    std::vector<double> weight;          // scratch
  };
  Filters NewFilters() const;
  // Consumes x_t and writes P(y_t | x_0..t) to probs[0..num_classes()): the
  // same mixture as Label() with filtered instead of smoothed posteriors.
  // O(num_classes * num_features) per step.
  void Step(const float* x, Filters* filters, float* probs) const;

 private:
  HmmSet(std::vector<EmissionKind> kinds,
         std::vector<std::optional<HmmModel>> models)
      : kinds_(std::move(kinds)), models_(std::move(models)) {}

  std::vector<EmissionKind> kinds_;
  std::vector<std::optional<HmmModel>> models_;
};

// Writes the set's parameters into bundle->parameters (see docs/engines.md
// for the tensors).
void WriteHmmSet(const HmmSet& set, v1::ModelBundle* bundle);

// Reads a set back from `bundle` (its classes and parameters).
// InvalidArgument naming the parameter for a missing tensor, a wrong shape
// or an invalid value.
[[nodiscard]] absl::StatusOr<HmmSet> ReadHmmSet(const v1::ModelBundle& bundle);

}  // namespace wentwrong::hmm
