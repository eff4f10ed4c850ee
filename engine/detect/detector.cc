#include "engine/detect/detector.h"

#include <utility>

#include "absl/strings/str_cat.h"
#include "engine/core/status_macros.h"
#include "engine/detect/detector_model.h"

namespace wentwrong::detect {
namespace {

using internal::DetectorModel;
using internal::WindowScorer;

class State final : public DetectorState {
 public:
  explicit State(const DetectorModel& model) : model_(model), scorer_(model) {}
  double Step(const float* x, int action) override {
    const int context = model_.ContextOf(x, action);
    const double raw = scorer_.Step(x, context);
    return raw -
           model_.threshold[model_.Slot(context, scorer_.steps_in_context())];
  }

 private:
  const DetectorModel& model_;
  WindowScorer scorer_;
};

class Detector final : public NominalDetector {
 public:
  explicit Detector(DetectorModel model) : model_(std::move(model)) {}
  int num_features() const override {
    return static_cast<int>(model_.kinds.size());
  }
  int window() const override { return model_.window; }
  std::unique_ptr<DetectorState> NewState() const override {
    return std::make_unique<State>(model_);
  }

 private:
  const DetectorModel model_;
};

}  // namespace

absl::StatusOr<std::unique_ptr<NominalDetector>> NominalDetector::Load(
    const v1::ModelBundle& bundle) {
  if (bundle.engine() != kDetectorBundleName) {
    return absl::InvalidArgumentError(
        absl::StrCat("detector bundle: engine is \"", bundle.engine(),
                     "\", want \"", kDetectorBundleName, "\""));
  }
  WW_ASSIGN_OR_RETURN(DetectorModel model, internal::ReadDetectorModel(bundle));
  const int schema_size = bundle.schema().features_size();
  if (schema_size > 0 && schema_size != static_cast<int>(model.kinds.size())) {
    return absl::InvalidArgumentError(absl::StrCat(
        "detector bundle: the schema has ", schema_size,
        " features, parameter \"feature_kind\" ", model.kinds.size()));
  }
  return std::unique_ptr<NominalDetector>(new Detector(std::move(model)));
}

}  // namespace wentwrong::detect
