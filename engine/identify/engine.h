// The identification engine: given the features of an episode so far, the
// probability of each class at every step.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "engine/core/types.h"

namespace wentwrong {

// The state of one episode inside one engine (LSTM cell and hidden state,
// HMM or CRF forward variables). Not thread-safe; one per episode.
class EngineState {
 public:
  virtual ~EngineState() = default;
  // Consumes x_t (num_features() floats) and writes P(y_t | x_0..t) over the
  // engine's classes to probs[0..num_classes()). Costs O(1) in the length of
  // the history: it never revisits earlier steps.
  virtual void Step(const float* x, float* probs) = 0;
};

// Per-step posteriors and labels over a whole history.
struct Labelling {
  FeatureMatrix posteriors;  // T x num_classes; rows sum to 1
  Labels labels;             // T class indices
};

// A trained engine. Immutable after it is loaded and safe for concurrent use
// by any number of episodes.
class Engine {
 public:
  virtual ~Engine() = default;
  Engine(const Engine&) = delete;
  Engine& operator=(const Engine&) = delete;

  // The registry name: "lstm", "hmm", "crf-lbfgs", "crf-arow".
  virtual const std::string& name() const = 0;
  // Class names; index 0 is the safe class.
  virtual const std::vector<std::string>& classes() const = 0;
  int num_classes() const { return static_cast<int>(classes().size()); }
  virtual int num_features() const = 0;

  // A fresh per-episode state for online use.
  virtual std::unique_ptr<EngineState> NewState() const = 0;

  // Labels every step of `history` (T x num_features(), T >= 1) with the
  // engine's whole-history inference (LSTM: the forward pass; HMM: model
  // selection by likelihood, then Viterbi; CRF: Viterbi and forward-backward
  // marginals). InvalidArgument if history has the wrong width or no rows.
  [[nodiscard]] virtual absl::StatusOr<Labelling> Label(
      const FeatureMatrix& history) const = 0;

 protected:
  Engine() = default;
};

}  // namespace wentwrong
