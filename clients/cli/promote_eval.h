// The parts of `wentwrong promote` that decide (docs/store.md, "Promote"):
// the deterministic split of the labelled fleet episodes, the union of the
// served set's training data with the fleet's, and the score of a model set
// on the held-out episodes, as wentwrongd answers them.
#pragma once

#include <map>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "engine/data/dataset.h"
#include "service/serving_models.h"
#include "service/session.h"

namespace wentwrong::cli {

// Labelled fleet episodes split per cause (the episode's labelled cause),
// in the order given (the store's record order, oldest first): the j-th
// episode of a cause (0-based) is held out when j % every == every - 1, so
// with every = 2 the 2nd, 4th, … of each cause. Indices into the episodes.
struct FleetSplit {
  std::vector<int> train;
  std::vector<int> held_out;
};
FleetSplit SplitFleet(const Dataset& fleet, int every);

// The served set's training data plus fleet.episodes[i] for every i in
// `fleet_train`: the base's info with the fleet's new classes appended (in
// the fleet's order), fleet episodes whose ids clash with a base episode's
// renamed "fleet-<id>". InvalidArgument when the safe class or the
// observation kind differ, naming both.
[[nodiscard]] absl::StatusOr<Dataset> MergeTrainingData(
    const Dataset& base, const Dataset& fleet,
    const std::vector<int>& fleet_train);

// How a model set did on the held-out episodes: an episode is right when
// the consensus cause of its End identification (the answer wentwrongd
// gives, UNKNOWN included) is its labelled cause.
struct HoldoutScore {
  int right = 0;
  int total = 0;
  std::map<std::string, std::pair<int, int>> by_cause;  // right, total
  std::vector<std::string> answers;  // per held-out episode, the cause
  double accuracy() const {
    return total > 0 ? static_cast<double>(right) / total : 0.0;
  }
  // {"right": r, "total": n, "accuracy": a, "by_cause": {"SLIP": [r, n]}}
  std::string Json() const;
  // "3/10 right (0.300): SLIP 0/5, DIS 3/5"
  std::string Line() const;
};

// Runs every episode of `held_out` through an in-process session on
// `models` (the episode's observations as the server stepped them) and
// scores its End answer.
HoldoutScore ScoreHoldout(
    const Dataset& fleet, const std::vector<int>& held_out,
    const std::shared_ptr<const service::ServingModelSet>& models,
    const service::SessionOptions& options);

}  // namespace wentwrong::cli
