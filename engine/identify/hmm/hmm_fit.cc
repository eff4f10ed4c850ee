// Estimation for HmmModel: the E-step (expected statistics from the scaled
// forward-backward pass), the M-step, and the fit from labelled steps
// (Rabiner 1989, eqs. 40a-c and 53-54 for the re-estimation formulas).
#include <algorithm>
#include <utility>

#include "absl/strings/str_cat.h"
#include "engine/core/status_macros.h"
#include "engine/identify/hmm/hmm_model.h"

namespace wentwrong::hmm {
namespace {

// Normalises `counts` into a probability vector with every entry at least
// `floor`; all-zero counts give `fallback`.
Eigen::VectorXd Normalise(const Eigen::VectorXd& counts, double floor,
                          const Eigen::VectorXd& fallback) {
  const double total = counts.sum();
  if (!(total > 0)) return fallback;
  Eigen::VectorXd p = (counts / total).cwiseMax(floor);
  return p / p.sum();
}

// The parameters that maximise the expected log-likelihood of `stats`;
// states or rows without mass keep `previous`.
HmmParameters Estimate(const std::vector<EmissionKind>& kinds,
                       const SufficientStats& stats,
                       const HmmParameters& previous,
                       const FitOptions& options) {
  HmmParameters p = previous;
  const int s_count = static_cast<int>(stats.initial.size());
  const double pf = options.probability_floor;
  p.initial = Normalise(stats.initial, pf, previous.initial);
  for (int r = 0; r < s_count; ++r) {
    p.transition.row(r) = Normalise(stats.transition.row(r).transpose(), pf,
                                    previous.transition.row(r).transpose())
                              .transpose();
  }
  const double bf = options.bernoulli_floor;
  for (int s = 0; s < s_count; ++s) {
    const double n = stats.occupancy(s);
    if (!(n > 0)) continue;
    for (int j = 0; j < static_cast<int>(kinds.size()); ++j) {
      const double mean = stats.sum_x(s, j) / n;
      if (kinds[j] == EmissionKind::kBernoulli) {
        p.mean(s, j) = std::clamp(mean, bf, 1 - bf);
        p.variance(s, j) = 0;
      } else if (kinds[j] != EmissionKind::kGaussian) {
        p.mean(s, j) = std::max(mean, bf);  // renormalised below
        p.variance(s, j) = 0;
      } else {
        p.mean(s, j) = mean;
        p.variance(s, j) = std::max(stats.sum_xx(s, j) / n - mean * mean,
                                    options.variance_floor);
      }
    }
  }
  for (const auto& [begin, end] : CategoricalGroups(kinds)) {
    for (int s = 0; s < s_count; ++s) {
      auto group = p.mean.row(s).segment(begin, end - begin);
      group /= group.sum();
    }
  }
  return p;
}

SufficientStats ZeroStats(int s, int f) {
  SufficientStats stats;
  stats.initial = Eigen::VectorXd::Zero(s);
  stats.transition = Eigen::MatrixXd::Zero(s, s);
  stats.occupancy = Eigen::VectorXd::Zero(s);
  stats.sum_x = Eigen::MatrixXd::Zero(s, f);
  stats.sum_xx = Eigen::MatrixXd::Zero(s, f);
  return stats;
}

}  // namespace

SufficientStats HmmModel::EmptyStats() const {
  return ZeroStats(num_states(), num_features());
}

void HmmModel::Accumulate(const FeatureMatrix& x,
                          SufficientStats* stats) const {
  const Eigen::MatrixXd log_b = LogEmissions(x);
  const ForwardBackward fb = ForwardBackwardPass(log_b);
  const Eigen::MatrixXd gamma = Posteriors(fb);
  const Eigen::MatrixXd xd = x.cast<double>();
  stats->initial += gamma.row(0).transpose();
  stats->occupancy += gamma.colwise().sum().transpose();
  // Row by row: the state count is tiny and x is row-major.
  for (int t = 0; t < x.rows(); ++t) {
    const Eigen::RowVectorXd v = xd.row(t);
    for (int s = 0; s < num_states(); ++s) {
      stats->sum_x.row(s) += gamma(t, s) * v;
      stats->sum_xx.row(s) += gamma(t, s) * v.cwiseAbs2();
    }
  }
  // xi_t(r, s) = alpha_hat_t(r) a_rs b_s(x_t+1) beta_hat_t+1(s) / c_t+1.
  for (int t = 0; t + 1 < x.rows(); ++t) {
    const Eigen::VectorXd w =
        (log_b.row(t + 1).transpose().array() - fb.log_scale(t + 1)).exp() *
        fb.beta_hat.row(t + 1).transpose().array();
    stats->transition.array() +=
        (fb.alpha_hat.row(t).transpose() * w.transpose()).array() *
        params_.transition.array();
  }
  stats->log_likelihood += fb.log_likelihood;
  stats->steps += x.rows();
}

absl::StatusOr<HmmModel> HmmModel::Maximize(const SufficientStats& stats,
                                            const FitOptions& options) const {
  return Create(kinds_, Estimate(kinds_, stats, params_, options));
}

absl::StatusOr<SufficientStats> LabelledStats(
    int num_states, const std::vector<EmissionKind>& kinds,
    const std::vector<const FeatureMatrix*>& sequences,
    const std::vector<const Labels*>& states) {
  const int f = static_cast<int>(kinds.size());
  if (num_states < 1 || f < 1 || sequences.size() != states.size()) {
    return absl::InvalidArgumentError(
        "labelled fit: needs states, features and one label list per "
        "sequence");
  }
  // Hard-assignment statistics, plus the statistics of every step.
  SufficientStats stats = ZeroStats(num_states, f);
  SufficientStats all = ZeroStats(1, f);
  for (size_t i = 0; i < sequences.size(); ++i) {
    const FeatureMatrix& x = *sequences[i];
    const Labels& y = *states[i];
    if (x.cols() != f || static_cast<long>(y.size()) != x.rows()) {
      return absl::InvalidArgumentError(absl::StrCat(
          "labelled fit: sequence ", i, " has ", x.cols(), " columns and ",
          y.size(), " labels for ", x.rows(), " rows; want ", f, " columns"));
    }
    for (int t = 0; t < x.rows(); ++t) {
      const Eigen::RowVectorXd v = x.row(t).cast<double>();
      all.occupancy(0) += 1;
      all.sum_x.row(0) += v;
      all.sum_xx.row(0) += v.cwiseAbs2();
      const int s = y[t];
      if (s < 0 || s >= num_states) continue;
      if (t == 0) stats.initial(s) += 1;
      if (t > 0 && y[t - 1] >= 0 && y[t - 1] < num_states) {
        stats.transition(y[t - 1], s) += 1;
      }
      stats.occupancy(s) += 1;
      stats.sum_x.row(s) += v;
      stats.sum_xx.row(s) += v.cwiseAbs2();
    }
  }
  if (all.occupancy(0) == 0) {
    return absl::InvalidArgumentError("labelled fit: no steps to fit");
  }
  for (int s = 0; s < num_states; ++s) {
    if (stats.occupancy(s) > 0) continue;
    stats.occupancy(s) = all.occupancy(0);
    stats.sum_x.row(s) = all.sum_x.row(0);
    stats.sum_xx.row(s) = all.sum_xx.row(0);
  }
  return stats;
}

absl::StatusOr<HmmModel> HmmModel::FitFromLabels(
    int num_states, std::vector<EmissionKind> kinds,
    const std::vector<const FeatureMatrix*>& sequences,
    const std::vector<const Labels*>& states, const FitOptions& options) {
  WW_ASSIGN_OR_RETURN(const SufficientStats stats,
                      LabelledStats(num_states, kinds, sequences, states));
  const int f = static_cast<int>(kinds.size());
  HmmParameters uniform{
      Eigen::VectorXd::Constant(num_states, 1.0 / num_states),
      Eigen::MatrixXd::Constant(num_states, num_states, 1.0 / num_states),
      Eigen::MatrixXd::Zero(num_states, f),
      Eigen::MatrixXd::Ones(num_states, f)};
  HmmParameters params = Estimate(kinds, stats, uniform, options);
  return Create(std::move(kinds), std::move(params));
}

}  // namespace wentwrong::hmm
