#include "engine/detect/detector_model.h"

#include <algorithm>
#include <cmath>

namespace wentwrong::detect::internal {

std::vector<hmm::EmissionKind> KindsFromSchema(
    const v1::FeatureSchema& schema) {
  using hmm::EmissionKind;
  const int f = schema.features_size();
  std::vector<EmissionKind> kinds(f, EmissionKind::kGaussian);
  for (int j = 0; j < f;) {
    const v1::FeatureSpec& spec = schema.features(j);
    if (spec.kind() != v1::FeatureSpec::KIND_INDICATOR) {
      ++j;
      continue;
    }
    int end = j + 1;
    while (end < f &&
           schema.features(end).kind() == v1::FeatureSpec::KIND_INDICATOR &&
           schema.features(end).group() == spec.group()) {
      ++end;
    }
    if (end - j == 1 || spec.group().empty()) {
      for (int k = j; k < end; ++k) kinds[k] = EmissionKind::kBernoulli;
    } else {
      kinds[j] = EmissionKind::kCategoricalFirst;
      for (int k = j + 1; k < end; ++k) {
        kinds[k] = EmissionKind::kCategoricalNext;
      }
    }
    j = end;
  }
  return kinds;
}

std::vector<int> ContextFeatures(const v1::FeatureSchema& schema,
                                 const std::string& column) {
  std::vector<int> out;
  for (int j = 0; j < schema.features_size(); ++j) {
    const v1::FeatureSpec& spec = schema.features(j);
    if (spec.kind() == v1::FeatureSpec::KIND_INDICATOR &&
        spec.group() == column) {
      out.push_back(j);
    }
  }
  return out;
}

WindowScorer::WindowScorer(const DetectorModel& model)
    : model_(model), ring_(std::max(model.window, 1), 0.0) {}

double WindowScorer::Step(const float* x, int context) {
  const int a = context >= 0 && context < model_.num_contexts() ? context : 0;
  if (a != action_) {
    filter_ = model_.models[a].NewFilter();
    action_ = a;
    in_context_ = 0;
  } else {
    ++in_context_;
  }
  const double before = filter_.log_likelihood;
  model_.models[a].FilterStep(x, &filter_);
  double step = filter_.log_likelihood - before;
  if (!std::isfinite(step) || step < kMinStepLogLikelihood) {
    step = kMinStepLogLikelihood;
  }
  // Keep the filter's running total small: only differences are used.
  filter_.log_likelihood = 0;
  const int w = static_cast<int>(ring_.size());
  if (filled_ == w) sum_ -= ring_[next_];
  ring_[next_] = step;
  sum_ += step;
  next_ = (next_ + 1) % w;
  if (filled_ < w) ++filled_;
  if (next_ == 0) {
    // Once per lap, re-add exactly (amortised O(1)) against drift.
    sum_ = 0;
    for (int k = 0; k < filled_; ++k) sum_ += ring_[k];
  }
  return -sum_ / filled_;
}

}  // namespace wentwrong::detect::internal
