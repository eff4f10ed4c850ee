// The HMM set in a model bundle. With C classes (C-1 class models) and F
// features, bundle.parameters holds:
//   feature_kind   [F]          0 Gaussian, 1 Bernoulli, 2 first member of
//                               a categorical group, 3 a further member
//   class_trained  [C-1]        1 if class k+1 has a model, else 0
//   initial        [C-1, 2]     P(y_0 = safe, anomaly) per class model
//   transition     [C-1, 2, 2]  row-stochastic per class model
//   mean           [C-1, 2, F]  Gaussian mean, Bernoulli or categorical p
//   variance       [C-1, 2, F]  Gaussian variance (0 for the others)
// and, if there is a safe model with S (1 or 2) states:
//   safe_initial   [S]
//   safe_transition [S, S]
//   safe_mean      [S, F]
//   safe_variance  [S, F]
// Rows of untrained class models hold placeholders and are not used.
#include <cmath>
#include <string>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "engine/core/status_macros.h"
#include "engine/identify/hmm/hmm_set.h"

namespace wentwrong::hmm {
namespace {

void Put(const std::string& name, std::vector<int64_t> shape,
         const std::vector<double>& values, v1::ModelBundle* bundle) {
  v1::Tensor& t = (*bundle->mutable_parameters())[name];
  t.Clear();
  for (int64_t d : shape) t.add_shape(d);
  for (double v : values) t.add_values(static_cast<float>(v));
}

// The tensor `name` with exactly `shape`, or InvalidArgument naming it.
absl::StatusOr<const v1::Tensor*> Get(const v1::ModelBundle& bundle,
                                      const std::string& name,
                                      const std::vector<int64_t>& shape) {
  auto it = bundle.parameters().find(name);
  if (it == bundle.parameters().end()) {
    return absl::InvalidArgumentError(
        absl::StrCat("hmm bundle: parameter \"", name, "\" is missing"));
  }
  const v1::Tensor& t = it->second;
  const std::vector<int64_t> got(t.shape().begin(), t.shape().end());
  int64_t size = 1;
  for (int64_t d : shape) size *= d;
  if (got != shape || t.values_size() != size) {
    return absl::InvalidArgumentError(
        absl::StrCat("hmm bundle: parameter \"", name, "\" has shape [",
                     absl::StrJoin(got, ","), "] and ", t.values_size(),
                     " values, want shape [", absl::StrJoin(shape, ","), "]"));
  }
  for (int i = 0; i < t.values_size(); ++i) {
    if (!std::isfinite(t.values(i))) {
      return absl::InvalidArgumentError(absl::StrCat(
          "hmm bundle: parameter \"", name, "\" value ", i, " is not finite"));
    }
  }
  return &t;
}

// Parameters of class model `m` (0-based among the class models) read from
// the stacked tensors.
HmmParameters ClassParameters(const v1::Tensor& initial,
                              const v1::Tensor& transition,
                              const v1::Tensor& mean,
                              const v1::Tensor& variance, int m, int f) {
  HmmParameters p{Eigen::VectorXd(2), Eigen::MatrixXd(2, 2),
                  Eigen::MatrixXd(2, f), Eigen::MatrixXd(2, f)};
  for (int s = 0; s < 2; ++s) {
    p.initial(s) = initial.values(m * 2 + s);
    for (int r = 0; r < 2; ++r) {
      p.transition(s, r) = transition.values((m * 2 + s) * 2 + r);
    }
    for (int j = 0; j < f; ++j) {
      p.mean(s, j) = mean.values((m * 2 + s) * f + j);
      p.variance(s, j) = variance.values((m * 2 + s) * f + j);
    }
  }
  return p;
}

// The entries of `m` in row-major order.
std::vector<double> RowMajor(const Eigen::MatrixXd& m) {
  std::vector<double> out;
  for (int r = 0; r < m.rows(); ++r) {
    for (int k = 0; k < m.cols(); ++k) out.push_back(m(r, k));
  }
  return out;
}

// Fills `out` (rows x cols) from a row-major tensor.
void FillRowMajor(const v1::Tensor& t, Eigen::MatrixXd* out) {
  for (int r = 0; r < out->rows(); ++r) {
    for (int k = 0; k < out->cols(); ++k) {
      (*out)(r, k) = t.values(r * out->cols() + k);
    }
  }
}

// The emission kind of every feature, from "feature_kind".
absl::StatusOr<std::vector<EmissionKind>> ReadKinds(
    const v1::ModelBundle& bundle) {
  auto it = bundle.parameters().find("feature_kind");
  if (it == bundle.parameters().end() || it->second.shape_size() != 1 ||
      it->second.shape(0) < 1) {
    return absl::InvalidArgumentError(
        "hmm bundle: parameter \"feature_kind\" is missing or not a "
        "non-empty vector");
  }
  const int f = static_cast<int>(it->second.shape(0));
  WW_ASSIGN_OR_RETURN(const v1::Tensor* t, Get(bundle, "feature_kind", {f}));
  std::vector<EmissionKind> kinds;
  for (float v : t->values()) {
    if (v != 0 && v != 1 && v != 2 && v != 3) {
      return absl::InvalidArgumentError(
          absl::StrCat("hmm bundle: parameter \"feature_kind\" holds ", v,
                       ", want 0, 1, 2 or 3"));
    }
    kinds.push_back(static_cast<EmissionKind>(static_cast<int>(v)));
  }
  return kinds;
}

// One entry per class; entry k >= 1 holds class k's model if it was trained.
absl::StatusOr<std::vector<std::optional<HmmModel>>> ReadClassModels(
    const v1::ModelBundle& bundle, const std::vector<EmissionKind>& kinds) {
  const int c = bundle.classes_size();
  const int f = static_cast<int>(kinds.size());
  WW_ASSIGN_OR_RETURN(const v1::Tensor* trained,
                      Get(bundle, "class_trained", {c - 1}));
  WW_ASSIGN_OR_RETURN(const v1::Tensor* initial,
                      Get(bundle, "initial", {c - 1, 2}));
  WW_ASSIGN_OR_RETURN(const v1::Tensor* transition,
                      Get(bundle, "transition", {c - 1, 2, 2}));
  WW_ASSIGN_OR_RETURN(const v1::Tensor* mean,
                      Get(bundle, "mean", {c - 1, 2, f}));
  WW_ASSIGN_OR_RETURN(const v1::Tensor* variance,
                      Get(bundle, "variance", {c - 1, 2, f}));
  std::vector<std::optional<HmmModel>> models(c);
  for (int m = 0; m + 1 < c; ++m) {
    const float flag = trained->values(m);
    if (flag != 0 && flag != 1) {
      return absl::InvalidArgumentError(
          absl::StrCat("hmm bundle: parameter \"class_trained\" holds ", flag,
                       ", want 0 or 1"));
    }
    if (flag == 0) continue;
    absl::StatusOr<HmmModel> model = HmmModel::Create(
        kinds, ClassParameters(*initial, *transition, *mean, *variance, m, f));
    if (!model.ok()) {
      return absl::InvalidArgumentError(
          absl::StrCat("hmm bundle: class model ", bundle.classes(m + 1), ": ",
                       model.status().message()));
    }
    models[m + 1] = *std::move(model);
  }
  return models;
}

// The safe model from the safe_* tensors (one or two states).
absl::StatusOr<HmmModel> ReadSafeModel(const v1::ModelBundle& bundle,
                                       const std::vector<EmissionKind>& kinds) {
  const v1::Tensor& initial_t = bundle.parameters().at("safe_initial");
  if (initial_t.shape_size() != 1 || initial_t.shape(0) < 1 ||
      initial_t.shape(0) > 2) {
    return absl::InvalidArgumentError(
        "hmm bundle: parameter \"safe_initial\" must have shape [1] or [2]");
  }
  const int s = static_cast<int>(initial_t.shape(0));
  const int f = static_cast<int>(kinds.size());
  WW_ASSIGN_OR_RETURN(const v1::Tensor* initial,
                      Get(bundle, "safe_initial", {s}));
  WW_ASSIGN_OR_RETURN(const v1::Tensor* transition,
                      Get(bundle, "safe_transition", {s, s}));
  WW_ASSIGN_OR_RETURN(const v1::Tensor* mean, Get(bundle, "safe_mean", {s, f}));
  WW_ASSIGN_OR_RETURN(const v1::Tensor* variance,
                      Get(bundle, "safe_variance", {s, f}));
  HmmParameters p{Eigen::VectorXd(s), Eigen::MatrixXd(s, s),
                  Eigen::MatrixXd(s, f), Eigen::MatrixXd(s, f)};
  Eigen::MatrixXd initial_row(1, s);
  FillRowMajor(*initial, &initial_row);
  p.initial = initial_row.row(0).transpose();
  FillRowMajor(*transition, &p.transition);
  FillRowMajor(*mean, &p.mean);
  FillRowMajor(*variance, &p.variance);
  absl::StatusOr<HmmModel> model = HmmModel::Create(kinds, std::move(p));
  if (!model.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat("hmm bundle: safe model: ", model.status().message()));
  }
  return model;
}

}  // namespace

void WriteHmmSet(const HmmSet& set, v1::ModelBundle* bundle) {
  const int c = set.num_classes();
  const int f = set.num_features();
  std::vector<double> kind, trained, initial, transition, mean, variance;
  for (EmissionKind k : set.kinds()) kind.push_back(static_cast<int>(k));
  for (int m = 1; m < c; ++m) {
    const std::optional<HmmModel>& model = set.models()[m];
    trained.push_back(model.has_value() ? 1 : 0);
    for (int s = 0; s < 2; ++s) {
      const HmmParameters* p = model ? &model->parameters() : nullptr;
      initial.push_back(p ? p->initial(s) : 0.5);
      for (int r = 0; r < 2; ++r) {
        transition.push_back(p ? p->transition(s, r) : 0.5);
      }
      for (int j = 0; j < f; ++j) {
        mean.push_back(p ? p->mean(s, j) : 0.5);
        variance.push_back(p ? p->variance(s, j) : 1.0);
      }
    }
  }
  Put("feature_kind", {f}, kind, bundle);
  Put("class_trained", {c - 1}, trained, bundle);
  Put("initial", {c - 1, 2}, initial, bundle);
  Put("transition", {c - 1, 2, 2}, transition, bundle);
  Put("mean", {c - 1, 2, f}, mean, bundle);
  Put("variance", {c - 1, 2, f}, variance, bundle);
  if (set.models()[0].has_value()) {
    const HmmParameters& p = set.models()[0]->parameters();
    const int s = static_cast<int>(p.initial.size());
    Put("safe_initial", {s}, RowMajor(p.initial), bundle);
    Put("safe_transition", {s, s}, RowMajor(p.transition), bundle);
    Put("safe_mean", {s, f}, RowMajor(p.mean), bundle);
    Put("safe_variance", {s, f}, RowMajor(p.variance), bundle);
  }
}

absl::StatusOr<HmmSet> ReadHmmSet(const v1::ModelBundle& bundle) {
  const int c = bundle.classes_size();
  if (c < 2) {
    return absl::InvalidArgumentError(
        absl::StrCat("hmm bundle: needs at least two classes, has ", c));
  }
  WW_ASSIGN_OR_RETURN(const std::vector<EmissionKind> kinds, ReadKinds(bundle));
  WW_ASSIGN_OR_RETURN(std::vector<std::optional<HmmModel>> models,
                      ReadClassModels(bundle, kinds));
  const auto& params = bundle.parameters();
  for (const char* name : {"safe_transition", "safe_mean", "safe_variance"}) {
    if (params.contains(name) && !params.contains("safe_initial")) {
      return absl::InvalidArgumentError(absl::StrCat(
          "hmm bundle: parameter \"", name, "\" without \"safe_initial\""));
    }
  }
  if (params.contains("safe_initial")) {
    WW_ASSIGN_OR_RETURN(models[0], ReadSafeModel(bundle, kinds));
  }
  absl::StatusOr<HmmSet> set = HmmSet::Create(kinds, std::move(models));
  if (!set.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat("hmm bundle: ", set.status().message()));
  }
  return set;
}

}  // namespace wentwrong::hmm
