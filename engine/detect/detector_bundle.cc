// The detector in a model bundle. With A contexts, S states and F features,
// bundle.parameters holds:
//   feature_kind    [F]        0 Gaussian, 1 Bernoulli, 2 first member of a
//                              categorical group, 3 a further member
//   context_feature [A - 1]    only for generic contexts: the feature index
//                              of context a's indicator is entry a - 1;
//                              without it the contexts are the
//                              kNumActionTypes action types
//   shared          [A]        1 if context a uses context 0's model, else 0
//   initial         [A, S]     P(y_0 = s) per context model
//   transition      [A, S, S]  row-stochastic per context model
//   mean            [A, S, F]  Gaussian mean, Bernoulli or categorical p
//   variance        [A, S, F]  Gaussian variance (0 for the others)
// and bundle.hyperparameters holds "window" (an integer >= 1), "bins" (an
// integer >= 1; 1 when absent), "threshold.<a>" for every context a (its
// last bin's) and "threshold.<a>.<b>" for its other bins b: the raw
// windowed score above which a step of context a (in bin b) fires (doubles,
// so that the calibration is exact).
#include <cmath>
#include <string>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "engine/core/status_macros.h"
#include "engine/detect/detector_model.h"

namespace wentwrong::detect::internal {
namespace {

void Put(const std::string& name, std::vector<int64_t> shape,
         const std::vector<double>& values, v1::ModelBundle* bundle) {
  v1::Tensor& t = (*bundle->mutable_parameters())[name];
  t.Clear();
  for (int64_t d : shape) t.add_shape(d);
  for (double v : values) t.add_values(static_cast<float>(v));
}

absl::Status Bad(const std::string& name, const std::string& why) {
  return absl::InvalidArgumentError(
      absl::StrCat("detector bundle: parameter \"", name, "\" ", why));
}

// The tensor `name` with exactly `shape` and finite values.
absl::StatusOr<const v1::Tensor*> Get(const v1::ModelBundle& bundle,
                                      const std::string& name,
                                      const std::vector<int64_t>& shape) {
  auto it = bundle.parameters().find(name);
  if (it == bundle.parameters().end()) return Bad(name, "is missing");
  const v1::Tensor& t = it->second;
  const std::vector<int64_t> got(t.shape().begin(), t.shape().end());
  int64_t size = 1;
  for (int64_t d : shape) size *= d;
  if (got != shape || t.values_size() != size) {
    return Bad(name,
               absl::StrCat("has shape [", absl::StrJoin(got, ","), "] and ",
                            t.values_size(), " values, want shape [",
                            absl::StrJoin(shape, ","), "]"));
  }
  for (int i = 0; i < t.values_size(); ++i) {
    if (!std::isfinite(t.values(i))) {
      return Bad(name, absl::StrCat("value ", i, " is not finite"));
    }
  }
  return &t;
}

// The first dimension of tensor `name` at position `dim`, if it exists.
absl::StatusOr<int> Dimension(const v1::ModelBundle& bundle,
                              const std::string& name, int dim) {
  auto it = bundle.parameters().find(name);
  if (it == bundle.parameters().end()) return Bad(name, "is missing");
  if (it->second.shape_size() <= dim || it->second.shape(dim) < 1) {
    return Bad(name, absl::StrCat("has no dimension ", dim));
  }
  return static_cast<int>(it->second.shape(dim));
}

absl::StatusOr<std::vector<hmm::EmissionKind>> ReadKinds(
    const v1::ModelBundle& bundle) {
  WW_ASSIGN_OR_RETURN(const int f, Dimension(bundle, "feature_kind", 0));
  WW_ASSIGN_OR_RETURN(const v1::Tensor* t, Get(bundle, "feature_kind", {f}));
  std::vector<hmm::EmissionKind> kinds;
  for (float v : t->values()) {
    if (v != 0 && v != 1 && v != 2 && v != 3) {
      return Bad("feature_kind", absl::StrCat("holds ", v, ", want 0 .. 3"));
    }
    kinds.push_back(static_cast<hmm::EmissionKind>(static_cast<int>(v)));
  }
  return kinds;
}

absl::StatusOr<double> Hyper(const v1::ModelBundle& bundle,
                             const std::string& name) {
  auto it = bundle.hyperparameters().find(name);
  if (it == bundle.hyperparameters().end()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "detector bundle: hyperparameter \"", name, "\" is missing"));
  }
  if (!std::isfinite(it->second)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "detector bundle: hyperparameter \"", name, "\" is not finite"));
  }
  return it->second;
}

// The hyperparameter of context a's threshold in bin b: the last bin's
// (the settled steps') is "threshold.<a>", as with one bin.
std::string ThresholdName(int a, int b, int bins) {
  return b == bins - 1 ? absl::StrCat("threshold.", a)
                       : absl::StrCat("threshold.", a, ".", b);
}

}  // namespace

void WriteDetectorModel(const DetectorModel& model, v1::ModelBundle* bundle) {
  const int a_count = static_cast<int>(model.models.size());
  const int s = model.models[0].num_states();
  const int f = static_cast<int>(model.kinds.size());
  std::vector<double> kind, shared, initial, transition, mean, variance;
  for (hmm::EmissionKind k : model.kinds) kind.push_back(static_cast<int>(k));
  for (int a = 0; a < a_count; ++a) {
    shared.push_back(model.shared[a] ? 1 : 0);
    const hmm::HmmParameters& p = model.models[a].parameters();
    for (int r = 0; r < s; ++r) {
      initial.push_back(p.initial(r));
      for (int c = 0; c < s; ++c) transition.push_back(p.transition(r, c));
      for (int j = 0; j < f; ++j) {
        mean.push_back(p.mean(r, j));
        variance.push_back(p.variance(r, j));
      }
    }
  }
  Put("feature_kind", {f}, kind, bundle);
  if (!model.context_features.empty()) {
    const std::vector<double> context(model.context_features.begin(),
                                      model.context_features.end());
    Put("context_feature", {static_cast<int64_t>(context.size())}, context,
        bundle);
  } else {
    bundle->mutable_parameters()->erase("context_feature");
  }
  Put("shared", {a_count}, shared, bundle);
  Put("initial", {a_count, s}, initial, bundle);
  Put("transition", {a_count, s, s}, transition, bundle);
  Put("mean", {a_count, s, f}, mean, bundle);
  Put("variance", {a_count, s, f}, variance, bundle);
  auto& hyper = *bundle->mutable_hyperparameters();
  hyper["window"] = model.window;
  hyper["bins"] = model.bins;
  for (int a = 0; a < a_count; ++a) {
    for (int b = 0; b < model.bins; ++b) {
      hyper[ThresholdName(a, b, model.bins)] =
          model.threshold[a * model.bins + b];
    }
  }
}

absl::StatusOr<DetectorModel> ReadDetectorModel(const v1::ModelBundle& bundle) {
  DetectorModel model;
  WW_ASSIGN_OR_RETURN(model.kinds, ReadKinds(bundle));
  const int f = static_cast<int>(model.kinds.size());
  int a_count = kNumActionTypes;
  if (bundle.parameters().contains("context_feature")) {
    WW_ASSIGN_OR_RETURN(const int k, Dimension(bundle, "context_feature", 0));
    WW_ASSIGN_OR_RETURN(const v1::Tensor* c,
                        Get(bundle, "context_feature", {k}));
    for (float v : c->values()) {
      const int j = static_cast<int>(v);
      if (v != j || j < 0 || j >= f ||
          model.kinds[j] == hmm::EmissionKind::kGaussian) {
        return Bad("context_feature",
                   absl::StrCat("holds ", v,
                                ", want the index of an indicator feature"));
      }
      model.context_features.push_back(j);
    }
    a_count = k + 1;
  }
  WW_ASSIGN_OR_RETURN(const int s, Dimension(bundle, "initial", 1));
  if (s > hmm::kMaxStates) {
    return Bad("initial",
               absl::StrCat("has ", s, " states; at most ", hmm::kMaxStates));
  }
  WW_ASSIGN_OR_RETURN(const v1::Tensor* shared,
                      Get(bundle, "shared", {a_count}));
  WW_ASSIGN_OR_RETURN(const v1::Tensor* initial,
                      Get(bundle, "initial", {a_count, s}));
  WW_ASSIGN_OR_RETURN(const v1::Tensor* transition,
                      Get(bundle, "transition", {a_count, s, s}));
  WW_ASSIGN_OR_RETURN(const v1::Tensor* mean,
                      Get(bundle, "mean", {a_count, s, f}));
  WW_ASSIGN_OR_RETURN(const v1::Tensor* variance,
                      Get(bundle, "variance", {a_count, s, f}));
  for (int a = 0; a < a_count; ++a) {
    const float flag = shared->values(a);
    if (flag != 0 && flag != 1) {
      return Bad("shared", absl::StrCat("holds ", flag, ", want 0 or 1"));
    }
    model.shared.push_back(flag == 1);
    hmm::HmmParameters p{Eigen::VectorXd(s), Eigen::MatrixXd(s, s),
                         Eigen::MatrixXd(s, f), Eigen::MatrixXd(s, f)};
    for (int r = 0; r < s; ++r) {
      p.initial(r) = initial->values(a * s + r);
      for (int c = 0; c < s; ++c) {
        p.transition(r, c) = transition->values((a * s + r) * s + c);
      }
      for (int j = 0; j < f; ++j) {
        p.mean(r, j) = mean->values((a * s + r) * f + j);
        p.variance(r, j) = variance->values((a * s + r) * f + j);
      }
    }
    absl::StatusOr<hmm::HmmModel> m = hmm::HmmModel::Create(model.kinds, p);
    if (!m.ok()) {
      return absl::InvalidArgumentError(absl::StrCat(
          "detector bundle: model of action ", a, ": ", m.status().message()));
    }
    model.models.push_back(*std::move(m));
  }
  WW_ASSIGN_OR_RETURN(const double window, Hyper(bundle, "window"));
  if (window < 1 || window > kMaxWindow || window != std::floor(window)) {
    return absl::InvalidArgumentError(
        absl::StrCat("detector bundle: hyperparameter \"window\" is ", window,
                     ", want an integer in 1 .. ", kMaxWindow));
  }
  model.window = static_cast<int>(window);
  if (bundle.hyperparameters().contains("bins")) {
    WW_ASSIGN_OR_RETURN(const double bins, Hyper(bundle, "bins"));
    if (bins < 1 || bins > kMaxBins || bins != std::floor(bins)) {
      return absl::InvalidArgumentError(
          absl::StrCat("detector bundle: hyperparameter \"bins\" is ", bins,
                       ", want an integer in 1 .. ", kMaxBins));
    }
    model.bins = static_cast<int>(bins);
  }
  for (int a = 0; a < a_count; ++a) {
    for (int b = 0; b < model.bins; ++b) {
      WW_ASSIGN_OR_RETURN(const double threshold,
                          Hyper(bundle, ThresholdName(a, b, model.bins)));
      model.threshold.push_back(threshold);
    }
  }
  return model;
}

}  // namespace wentwrong::detect::internal
