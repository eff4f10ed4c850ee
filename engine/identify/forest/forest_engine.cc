#include "engine/identify/forest/forest_engine.h"

#include <algorithm>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "engine/core/status_macros.h"
#include "engine/identify/forest/forest_model.h"
#include "engine/identify/forest/forest_params.h"
#include "engine/identify/forest/forest_train.h"

namespace wentwrong::forest {
namespace {

const std::string& EngineName() {
  static const std::string* name = new std::string("forest");
  return *name;
}

// The forest has no memory of its own: a step's probabilities are the
// trees' votes on that step's features.
class ForestState final : public EngineState {
 public:
  explicit ForestState(const PackedForest& forest) : forest_(forest) {}
  void Step(const float* x, float* probs) override {
    forest_.Predict(x, probs);
  }

 private:
  const PackedForest& forest_;
};

class ForestEngine final : public Engine {
 public:
  ForestEngine(std::vector<std::string> classes, ForestModel forest)
      : classes_(std::move(classes)),
        forest_(std::move(forest)),
        packed_(forest_) {}

  const std::string& name() const override { return EngineName(); }
  const std::vector<std::string>& classes() const override { return classes_; }
  int num_features() const override { return forest_.num_features; }

  std::unique_ptr<EngineState> NewState() const override {
    return std::make_unique<ForestState>(packed_);
  }

  absl::StatusOr<Labelling> Label(const FeatureMatrix& history) const override {
    if (history.rows() < 1) {
      return absl::InvalidArgumentError("forest: the history has no steps");
    }
    if (history.cols() != num_features()) {
      return absl::InvalidArgumentError(
          absl::StrCat("forest: the history has ", history.cols(),
                       " features, the model ", num_features()));
    }
    Labelling out;
    out.posteriors.resize(history.rows(), num_classes());
    out.labels.resize(static_cast<size_t>(history.rows()));
    for (Eigen::Index t = 0; t < history.rows(); ++t) {
      float* probs = out.posteriors.row(t).data();
      packed_.Predict(history.row(t).data(), probs);
      // Ties go to the lower class index.
      out.labels[static_cast<size_t>(t)] = static_cast<int>(
          std::max_element(probs, probs + num_classes()) - probs);
    }
    return out;
  }

 private:
  const std::vector<std::string> classes_;
  const ForestModel forest_;
  const PackedForest packed_;  // what Step and Label walk
};

}  // namespace

absl::StatusOr<std::unique_ptr<Engine>> LoadForestEngine(
    const v1::ModelBundle& bundle) {
  if (bundle.engine() != EngineName()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "forest bundle: engine is \"", bundle.engine(), "\", want \"forest\""));
  }
  const int classes = bundle.classes_size();
  if (classes < 2) {
    return absl::InvalidArgumentError("forest bundle: fewer than two classes");
  }
  const int features = bundle.schema().features_size();
  if (features < 1) {
    return absl::InvalidArgumentError("forest bundle: the schema is empty");
  }
  WW_ASSIGN_OR_RETURN(ForestModel forest,
                      ReadForest(bundle, features, classes));
  std::vector<std::string> names(bundle.classes().begin(),
                                 bundle.classes().end());
  return std::make_unique<ForestEngine>(std::move(names), std::move(forest));
}

EngineKind Kind() {
  return EngineKind{
      .name = EngineName(),
      .description =
          "a random forest (OpenCV's random trees) labels every step from "
          "its features; probabilities are the trees' vote shares",
      .params_help = ForestParamsHelp(),
      .train = TrainForest,
      .load = LoadForestEngine,
  };
}

}  // namespace wentwrong::forest
