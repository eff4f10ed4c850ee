#include "engine/identify/hmm/hmm_engine.h"

#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "engine/core/status_macros.h"
#include "engine/identify/hmm/hmm_params.h"
#include "engine/identify/hmm/hmm_set.h"
#include "engine/identify/hmm/hmm_train.h"

namespace wentwrong::hmm {
namespace {

const std::string& EngineName() {
  static const std::string* name = new std::string("hmm");
  return *name;
}

// One episode's forward filters.
class HmmEngineState final : public EngineState {
 public:
  explicit HmmEngineState(const HmmSet& set)
      : set_(set), filters_(set.NewFilters()) {}
  void Step(const float* x, float* probs) override {
    set_.Step(x, &filters_, probs);
  }

 private:
  const HmmSet& set_;
  HmmSet::Filters filters_;
};

class HmmEngine final : public Engine {
 public:
  HmmEngine(std::vector<std::string> classes, HmmSet set)
      : classes_(std::move(classes)), set_(std::move(set)) {}

  const std::string& name() const override { return EngineName(); }
  const std::vector<std::string>& classes() const override { return classes_; }
  int num_features() const override { return set_.num_features(); }

  std::unique_ptr<EngineState> NewState() const override {
    return std::make_unique<HmmEngineState>(set_);
  }

  absl::StatusOr<Labelling> Label(const FeatureMatrix& history) const override {
    if (history.rows() < 1) {
      return absl::InvalidArgumentError("hmm: the history has no steps");
    }
    if (history.cols() != num_features()) {
      return absl::InvalidArgumentError(
          absl::StrCat("hmm: the history has ", history.cols(),
                       " features, the model ", num_features()));
    }
    return set_.Label(history);
  }

 private:
  const std::vector<std::string> classes_;
  const HmmSet set_;
};

}  // namespace

absl::StatusOr<std::unique_ptr<Engine>> LoadHmmEngine(
    const v1::ModelBundle& bundle) {
  if (bundle.engine() != EngineName()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "hmm bundle: engine is \"", bundle.engine(), "\", want \"hmm\""));
  }
  WW_ASSIGN_OR_RETURN(HmmSet set, ReadHmmSet(bundle));
  const int schema_size = bundle.schema().features_size();
  if (schema_size > 0 && schema_size != set.num_features()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "hmm bundle: the schema has ", schema_size,
        " features, parameter \"feature_kind\" ", set.num_features()));
  }
  std::vector<std::string> classes(bundle.classes().begin(),
                                   bundle.classes().end());
  return std::make_unique<HmmEngine>(std::move(classes), std::move(set));
}

EngineKind Kind() {
  return EngineKind{
      .name = EngineName(),
      .description =
          "one two-state HMM (safe, anomaly) per anomaly class with Gaussian "
          "and Bernoulli emissions, Baum-Welch refined; the most likely "
          "model's Viterbi path labels the steps",
      .params_help = HmmParamsHelp(),
      .train = TrainHmm,
      .load = LoadHmmEngine,
  };
}

}  // namespace wentwrong::hmm
