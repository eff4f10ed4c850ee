// Engines by name: how to train one and how to load a trained one. Adding an
// engine is a new folder under engine/identify/ and one line in registry.cc.
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "engine/core/types.h"
#include "engine/identify/engine.h"
#include "wentwrong/v1/model.pb.h"

namespace wentwrong {

// Encoded training episodes. Every sequence has num_features columns and
// labels in [0, classes.size()).
struct TrainingSet {
  std::vector<std::string> classes;  // classes[0] is safe
  int num_features = 0;
  std::vector<LabelledSequence> sequences;
};

// One point of the training curve.
struct TrainProgress {
  int epoch = 0;  // 1-based
  int epochs = 0;
  double loss = 0;  // mean per-step loss of the epoch
  double f1 = 0;    // macro F-score of the training steps
  double elapsed_seconds = 0;
  double remaining_seconds = 0;  // estimate
};
using ProgressFn = std::function<void(const TrainProgress&)>;

// Engine hyper-parameters as given on the command line (--param key=value).
// Each engine documents its keys and defaults; an unknown key or a bad value
// is InvalidArgument naming it.
using ParamMap = std::map<std::string, std::string>;

struct TrainOptions {
  uint64_t seed = 1;
  // Worker threads the trainer may use (>= 1).
  int threads = 2;
  ParamMap params;
  // Called after every epoch (or iteration); may be empty.
  ProgressFn progress;
};

struct TrainResult {
  // engine, parameters and hyperparameters filled in; the caller adds
  // classes, schema and provenance.
  v1::ModelBundle bundle;
  std::vector<TrainProgress> curve;
};

using TrainFn = std::function<absl::StatusOr<TrainResult>(const TrainingSet&,
                                                          const TrainOptions&)>;
// Builds an engine from a complete bundle; InvalidArgument naming the
// parameter for a bundle that is inconsistent (shapes, class count).
using LoadFn = std::function<absl::StatusOr<std::unique_ptr<Engine>>(
    const v1::ModelBundle&)>;

struct EngineKind {
  std::string name;
  std::string description;
  // One line per hyper-parameter: "key (default): meaning".
  std::vector<std::string> params_help;
  TrainFn train;
  LoadFn load;
};

// Every registered engine, in a fixed order.
const std::vector<EngineKind>& EngineKinds();

// NotFound listing the known names if `name` is not registered.
[[nodiscard]] absl::StatusOr<const EngineKind*> FindEngineKind(
    std::string_view name);

// Loads `bundle` with the engine its `engine` field names.
[[nodiscard]] absl::StatusOr<std::unique_ptr<Engine>> LoadEngine(
    const v1::ModelBundle& bundle);

// "lstm,hmm" -> {"lstm", "hmm"}; "all" -> every registered name. NotFound
// for an unknown name.
[[nodiscard]] absl::StatusOr<std::vector<std::string>> ParseEngineList(
    std::string_view list);

}  // namespace wentwrong
