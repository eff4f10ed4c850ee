#include "engine/identify/hmm/hmm_model.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <utility>

#include "absl/strings/str_cat.h"
#include "engine/core/status_macros.h"

namespace wentwrong::hmm {
namespace {

constexpr double kSumTolerance = 1e-3;

bool IsCategorical(EmissionKind k) {
  return k == EmissionKind::kCategoricalFirst ||
         k == EmissionKind::kCategoricalNext;
}

// A kCategoricalNext must continue a group.
absl::Status CheckKinds(const std::vector<EmissionKind>& kinds) {
  for (size_t j = 0; j < kinds.size(); ++j) {
    if (kinds[j] == EmissionKind::kCategoricalNext &&
        (j == 0 || !IsCategorical(kinds[j - 1]))) {
      return absl::InvalidArgumentError(absl::StrCat(
          "feature ", j, " continues a categorical group that never began"));
    }
  }
  return absl::OkStatus();
}

// The categorical p of every group sum to 1 in every state.
absl::Status CheckGroups(const std::vector<EmissionKind>& kinds,
                         const HmmParameters& p) {
  for (const auto& [begin, end] : CategoricalGroups(kinds)) {
    for (int s = 0; s < p.mean.rows(); ++s) {
      const double sum = p.mean.row(s).segment(begin, end - begin).sum();
      if (std::abs(sum - 1) > kSumTolerance) {
        return absl::InvalidArgumentError(
            absl::StrCat("mean[", s, "][", begin, "..", end - 1, "] sums to ",
                         sum, ", not 1 (a categorical group)"));
      }
    }
  }
  return absl::OkStatus();
}

absl::Status CheckShape(const char* name, long rows, long cols, long want_rows,
                        long want_cols) {
  if (rows == want_rows && cols == want_cols) return absl::OkStatus();
  return absl::InvalidArgumentError(absl::StrCat(name, " has shape ", rows, "x",
                                                 cols, ", want ", want_rows,
                                                 "x", want_cols));
}

// Every entry positive and finite, every row summing to 1.
absl::Status CheckStochastic(const char* name, const Eigen::MatrixXd& m) {
  for (int r = 0; r < m.rows(); ++r) {
    for (int c = 0; c < m.cols(); ++c) {
      const double v = m(r, c);
      if (!std::isfinite(v) || v <= 0 || v > 1) {
        return absl::InvalidArgumentError(
            absl::StrCat(name, "[", r, "][", c, "] = ", v,
                         " is not a probability in (0, 1]"));
      }
    }
    const double sum = m.row(r).sum();
    if (std::abs(sum - 1) > kSumTolerance) {
      return absl::InvalidArgumentError(
          absl::StrCat(name, " row ", r, " sums to ", sum, ", not 1"));
    }
  }
  return absl::OkStatus();
}

absl::Status CheckEmissions(const std::vector<EmissionKind>& kinds,
                            const HmmParameters& p) {
  for (int s = 0; s < p.mean.rows(); ++s) {
    for (int j = 0; j < p.mean.cols(); ++j) {
      const double mean = p.mean(s, j);
      const double var = p.variance(s, j);
      const std::string where = absl::StrCat("[", s, "][", j, "]");
      if (!std::isfinite(mean) || !std::isfinite(var)) {
        return absl::InvalidArgumentError(
            absl::StrCat("mean or variance", where, " is not finite"));
      }
      if (kinds[j] == EmissionKind::kGaussian && var <= 0) {
        return absl::InvalidArgumentError(
            absl::StrCat("variance", where, " = ", var, " is not positive"));
      }
      if (kinds[j] == EmissionKind::kBernoulli && (mean <= 0 || mean >= 1)) {
        return absl::InvalidArgumentError(
            absl::StrCat("mean", where, " = ", mean,
                         " is not a Bernoulli probability in (0, 1)"));
      }
      if (IsCategorical(kinds[j]) && (mean <= 0 || mean > 1)) {
        return absl::InvalidArgumentError(
            absl::StrCat("mean", where, " = ", mean,
                         " is not a categorical probability in (0, 1]"));
      }
    }
  }
  return absl::OkStatus();
}

// pred(s) = sum_r alpha(r) a(r, s): one step of the chain. Written out
// because the matrices are tiny (2 x 2).
Eigen::VectorXd Propagate(const Eigen::MatrixXd& a,
                          const Eigen::VectorXd& alpha) {
  Eigen::VectorXd pred = Eigen::VectorXd::Zero(a.cols());
  for (int r = 0; r < a.rows(); ++r) {
    for (int s = 0; s < a.cols(); ++s) pred(s) += alpha(r) * a(r, s);
  }
  return pred;
}

// out(r) = sum_s a(r, s) w(s): one step of the backward recursion.
Eigen::VectorXd PropagateBack(const Eigen::MatrixXd& a,
                              const Eigen::VectorXd& w) {
  Eigen::VectorXd out = Eigen::VectorXd::Zero(a.rows());
  for (int r = 0; r < a.rows(); ++r) {
    for (int s = 0; s < a.cols(); ++s) out(r) += a(r, s) * w(s);
  }
  return out;
}

}  // namespace

std::vector<std::pair<int, int>> CategoricalGroups(
    const std::vector<EmissionKind>& kinds) {
  std::vector<std::pair<int, int>> groups;
  const int f = static_cast<int>(kinds.size());
  for (int j = 0; j < f; ++j) {
    if (kinds[j] != EmissionKind::kCategoricalFirst) continue;
    int end = j + 1;
    while (end < f && kinds[end] == EmissionKind::kCategoricalNext) ++end;
    groups.emplace_back(j, end);
  }
  return groups;
}

HmmModel::HmmModel(std::vector<EmissionKind> kinds, HmmParameters params)
    : kinds_(std::move(kinds)),
      params_(std::move(params)),
      groups_(CategoricalGroups(kinds_)) {
  Precompute();
}

absl::StatusOr<HmmModel> HmmModel::Create(std::vector<EmissionKind> kinds,
                                          HmmParameters params) {
  const long s = params.initial.size();
  const long f = static_cast<long>(kinds.size());
  if (s < 1 || s > kMaxStates) {
    return absl::InvalidArgumentError(absl::StrCat(
        "initial has ", s, " states; a model has 1 to ", kMaxStates));
  }
  if (f < 1) return absl::InvalidArgumentError("the model has no features");
  WW_RETURN_IF_ERROR(CheckShape("transition", params.transition.rows(),
                                params.transition.cols(), s, s));
  WW_RETURN_IF_ERROR(
      CheckShape("mean", params.mean.rows(), params.mean.cols(), s, f));
  WW_RETURN_IF_ERROR(CheckShape("variance", params.variance.rows(),
                                params.variance.cols(), s, f));
  WW_RETURN_IF_ERROR(CheckStochastic("initial", params.initial.transpose()));
  WW_RETURN_IF_ERROR(CheckStochastic("transition", params.transition));
  WW_RETURN_IF_ERROR(CheckKinds(kinds));
  WW_RETURN_IF_ERROR(CheckEmissions(kinds, params));
  WW_RETURN_IF_ERROR(CheckGroups(kinds, params));
  return HmmModel(std::move(kinds), std::move(params));
}

void HmmModel::Precompute() {
  const int s_count = num_states();
  const int f_count = num_features();
  log_initial_ = params_.initial.array().log();
  log_transition_ = params_.transition.array().log();
  quad_.resize(s_count, f_count);
  lin_.resize(s_count, f_count);
  constant_.resize(s_count, f_count);
  for (int s = 0; s < s_count; ++s) {
    for (int j = 0; j < f_count; ++j) {
      const double mean = params_.mean(s, j);
      if (kinds_[j] == EmissionKind::kGaussian) {
        const double inv = 1.0 / params_.variance(s, j);
        quad_(s, j) = -0.5 * inv;
        lin_(s, j) = mean * inv;
        constant_(s, j) =
            -0.5 * (std::log(2 * std::numbers::pi * params_.variance(s, j)) +
                    mean * mean * inv);
      } else if (kinds_[j] == EmissionKind::kBernoulli) {
        quad_(s, j) = 0;
        lin_(s, j) = std::log(mean) - std::log1p(-mean);
        constant_(s, j) = std::log1p(-mean);
      } else {  // categorical: x_j log p_j
        quad_(s, j) = 0;
        lin_(s, j) = std::log(mean);
        constant_(s, j) = 0;
      }
    }
  }
  log_norm_ = constant_.rowwise().sum();
}

double HmmModel::LogEmission(const float* x, int state) const {
  double acc = log_norm_(state);
  const double* quad = quad_.row(state).data();
  const double* lin = lin_.row(state).data();
  for (int j = 0; j < num_features(); ++j) {
    const double v = x[j];
    if (!std::isfinite(v)) {
      acc -= constant_(state, j);
      continue;
    }
    acc += (quad[j] * v + lin[j]) * v;
  }
  return acc;
}

Eigen::MatrixXd HmmModel::LogEmissions(const FeatureMatrix& x) const {
  Eigen::MatrixXd log_b(x.rows(), num_states());
  for (int t = 0; t < x.rows(); ++t) {
    for (int s = 0; s < num_states(); ++s) {
      log_b(t, s) = LogEmission(x.row(t).data(), s);
    }
  }
  return log_b;
}

ForwardBackward HmmModel::Forward(const Eigen::MatrixXd& log_b) const {
  const int t_count = static_cast<int>(log_b.rows());
  ForwardBackward fb;
  fb.alpha_hat.resize(t_count, num_states());
  fb.log_scale.resize(t_count);
  Eigen::VectorXd pred = params_.initial;
  for (int t = 0; t < t_count; ++t) {
    if (t > 0) {
      pred = Propagate(params_.transition, fb.alpha_hat.row(t - 1).transpose());
    }
    const double top = log_b.row(t).maxCoeff();
    Eigen::VectorXd a =
        pred.array() * (log_b.row(t).transpose().array() - top).exp();
    const double c = a.sum();
    fb.alpha_hat.row(t) = a.transpose() / c;
    fb.log_scale(t) = std::log(c) + top;
  }
  fb.log_likelihood = fb.log_scale.sum();
  return fb;
}

ForwardBackward HmmModel::ForwardBackwardPass(
    const Eigen::MatrixXd& log_b) const {
  ForwardBackward fb = Forward(log_b);
  const int t_count = static_cast<int>(log_b.rows());
  fb.beta_hat.resize(t_count, num_states());
  fb.beta_hat.row(t_count - 1).setOnes();
  for (int t = t_count - 2; t >= 0; --t) {
    // w(r) = b_r(x_t+1) / c_t+1.
    Eigen::VectorXd w =
        (log_b.row(t + 1).transpose().array() - fb.log_scale(t + 1)).exp() *
        fb.beta_hat.row(t + 1).transpose().array();
    fb.beta_hat.row(t) = PropagateBack(params_.transition, w).transpose();
  }
  return fb;
}

Labels HmmModel::Viterbi(const Eigen::MatrixXd& log_b, double* log_prob) const {
  const int t_count = static_cast<int>(log_b.rows());
  const int s_count = num_states();
  Eigen::MatrixXi back(t_count, s_count);
  Eigen::VectorXd v = log_initial_ + log_b.row(0).transpose();
  Eigen::VectorXd next(s_count);
  for (int t = 1; t < t_count; ++t) {
    for (int s = 0; s < s_count; ++s) {
      int best = 0;
      double best_v = v(0) + log_transition_(0, s);
      for (int r = 1; r < s_count; ++r) {
        const double cand = v(r) + log_transition_(r, s);
        if (cand > best_v) best_v = cand, best = r;
      }
      next(s) = best_v + log_b(t, s);
      back(t, s) = best;
    }
    v.swap(next);
  }
  Labels path(t_count);
  int state = 0;
  v.maxCoeff(&state);
  if (log_prob != nullptr) *log_prob = v(state);
  for (int t = t_count - 1; t >= 0; --t) {
    path[t] = state;
    if (t > 0) state = back(t, state);
  }
  return path;
}

void HmmModel::FilterStep(const float* x, Filter* filter) const {
  const int s_count = num_states();
  StateVector log_b(s_count);
  // The top by hand, not log_b.maxCoeff(): GCC 12 with AVX (-march=native
  // on some CPUs) warns falsely that Eigen's packet reduction over a vector
  // of at most kMaxStates reads past it (-Warray-bounds).
  double top = -std::numeric_limits<double>::infinity();
  for (int s = 0; s < s_count; ++s) {
    log_b(s) = LogEmission(x, s);
    top = std::max(top, log_b(s));
  }
  StateVector pred(s_count);
  if (filter->alpha.size() == 0) {
    pred = params_.initial;
  } else {
    pred.setZero();
    for (int r = 0; r < s_count; ++r) {
      for (int s = 0; s < s_count; ++s) {
        pred(s) += filter->alpha(r) * params_.transition(r, s);
      }
    }
  }
  filter->alpha = pred.array() * (log_b.array() - top).exp();
  const double c = filter->alpha.sum();
  filter->alpha /= c;
  filter->log_likelihood += std::log(c) + top;
}

Eigen::MatrixXd LogAlpha(const ForwardBackward& fb) {
  Eigen::MatrixXd out = fb.alpha_hat.array().log();
  double cum = 0;
  for (int t = 0; t < out.rows(); ++t) {
    cum += fb.log_scale(t);
    out.row(t).array() += cum;
  }
  return out;
}

Eigen::MatrixXd LogBeta(const ForwardBackward& fb) {
  Eigen::MatrixXd out = fb.beta_hat.array().log();
  double cum = 0;
  for (int t = static_cast<int>(out.rows()) - 1; t >= 0; --t) {
    out.row(t).array() += cum;
    cum += fb.log_scale(t);
  }
  return out;
}

Eigen::MatrixXd Posteriors(const ForwardBackward& fb) {
  Eigen::MatrixXd gamma = fb.alpha_hat.cwiseProduct(fb.beta_hat);
  for (int t = 0; t < gamma.rows(); ++t) gamma.row(t) /= gamma.row(t).sum();
  return gamma;
}

}  // namespace wentwrong::hmm
