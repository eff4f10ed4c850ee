#include "engine/identify/hmm/hmm_set.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>

#include "absl/strings/str_cat.h"

namespace wentwrong::hmm {
namespace {

constexpr double kNegInf = -std::numeric_limits<double>::infinity();

// P(model m | x) from log-likelihoods under a uniform prior over the present
// models (absent ones have -infinity and get 0), written to `p`.
void ModelPosterior(const std::vector<double>& log_lik,
                    std::vector<double>* p) {
  const double top = *std::max_element(log_lik.begin(), log_lik.end());
  p->assign(log_lik.size(), 0.0);
  double total = 0;
  for (size_t m = 0; m < log_lik.size(); ++m) {
    if (log_lik[m] == kNegInf) continue;
    (*p)[m] = std::exp(log_lik[m] - top);
    total += (*p)[m];
  }
  for (double& v : *p) v /= total;
}

}  // namespace

absl::StatusOr<HmmSet> HmmSet::Create(
    std::vector<EmissionKind> kinds,
    std::vector<std::optional<HmmModel>> models) {
  if (models.size() < 2) {
    return absl::InvalidArgumentError("an HMM set needs at least two classes");
  }
  bool any_class = false;
  for (size_t m = 0; m < models.size(); ++m) {
    if (!models[m].has_value()) continue;
    const int states = models[m]->num_states();
    if (m == 0 ? states > 2 : states != 2) {
      return absl::InvalidArgumentError(absl::StrCat("model ", m, " has ",
                                                     states, " states, want ",
                                                     m == 0 ? "1 or 2" : "2"));
    }
    if (models[m]->kinds() != kinds) {
      return absl::InvalidArgumentError(
          absl::StrCat("model ", m, " has other feature kinds than the set"));
    }
    if (m > 0) any_class = true;
  }
  if (!any_class) {
    return absl::InvalidArgumentError("an HMM set needs a class model");
  }
  return HmmSet(std::move(kinds), std::move(models));
}

Labelling HmmSet::Label(const FeatureMatrix& x,
                        std::vector<double>* log_likelihoods) const {
  const int k_count = num_classes();
  const int t_count = static_cast<int>(x.rows());
  std::vector<double> log_lik(k_count, kNegInf);
  std::vector<Eigen::MatrixXd> log_b(k_count);
  std::vector<Eigen::MatrixXd> gamma(k_count);
  int best = -1;
  for (int m = 0; m < k_count; ++m) {
    if (!models_[m].has_value()) continue;
    log_b[m] = models_[m]->LogEmissions(x);
    const ForwardBackward fb = models_[m]->ForwardBackwardPass(log_b[m]);
    log_lik[m] = fb.log_likelihood;
    gamma[m] = Posteriors(fb);
    if (best < 0 || log_lik[m] > log_lik[best]) best = m;
  }
  std::vector<double> p_model;
  ModelPosterior(log_lik, &p_model);
  Labelling out;
  out.posteriors = FeatureMatrix::Zero(t_count, k_count);
  for (int m = 0; m < k_count; ++m) {
    if (p_model[m] == 0) continue;
    for (int t = 0; t < t_count; ++t) {
      if (m == 0) {  // every state of the safe model is safe
        out.posteriors(t, kSafeClass) += static_cast<float>(p_model[0]);
        continue;
      }
      out.posteriors(t, kSafeClass) +=
          static_cast<float>(p_model[m] * gamma[m](t, 0));
      out.posteriors(t, m) += static_cast<float>(p_model[m] * gamma[m](t, 1));
    }
  }
  out.labels.assign(t_count, kSafeClass);
  if (best > 0) {
    const Labels path = models_[best]->Viterbi(log_b[best], nullptr);
    for (int t = 0; t < t_count; ++t) {
      out.labels[t] = path[t] == 1 ? best : kSafeClass;
    }
  }
  if (log_likelihoods != nullptr) *log_likelihoods = std::move(log_lik);
  return out;
}

HmmSet::Filters HmmSet::NewFilters() const {
  Filters filters;
  filters.models.resize(models_.size());
  filters.log_likelihood.resize(models_.size());
  filters.weight.resize(models_.size());
  return filters;
}

void HmmSet::Step(const float* x, Filters* filters, float* probs) const {
  const int k_count = num_classes();
  std::vector<double>& log_lik = filters->log_likelihood;
  for (int m = 0; m < k_count; ++m) {
    log_lik[m] = kNegInf;
    if (!models_[m].has_value()) continue;
    models_[m]->FilterStep(x, &filters->models[m]);
    log_lik[m] = filters->models[m].log_likelihood;
  }
  const std::vector<double>& p_model = filters->weight;
  ModelPosterior(log_lik, &filters->weight);
  double safe = 0;
  for (int m = 0; m < k_count; ++m) {
    if (m == 0 || !models_[m].has_value()) {
      probs[m] = 0;
      safe += p_model[m];
      continue;
    }
    const StateVector& alpha = filters->models[m].alpha;
    safe += p_model[m] * alpha(0);
    probs[m] = static_cast<float>(p_model[m] * alpha(1));
  }
  probs[kSafeClass] = static_cast<float>(safe);
}

}  // namespace wentwrong::hmm
