// One hidden Markov model with a handful of states (the engine uses two:
// state 0 safe, state 1 anomaly; and a one-state model for safe episodes).
// Emissions are independent given the state: a Gaussian per continuous
// feature, a Bernoulli per indicator feature (Rabiner 1989, "A tutorial on
// hidden Markov models", sections III and V for the scaled recursions).
#pragma once

#include <Eigen/Core>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "engine/core/types.h"

namespace wentwrong::hmm {

// How one feature is emitted.
enum class EmissionKind {
  kGaussian = 0,   // N(x; mean, variance)
  kBernoulli = 1,  // p^x (1-p)^(1-x) with p = mean; x is 0 or 1
  // A one-hot group, emitted as one categorical variable: its first member,
  // then the members that follow it. Member j contributes x_j log p_j with
  // p_j = mean; the p of a group sum to 1.
  kCategoricalFirst = 2,
  kCategoricalNext = 3,
};

// The [begin, end) column ranges of the categorical groups of `kinds`.
std::vector<std::pair<int, int>> CategoricalGroups(
    const std::vector<EmissionKind>& kinds);

// Models have at most this many states, so that online filtering keeps its
// vectors on the stack.
inline constexpr int kMaxStates = 4;
using StateVector = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kMaxStates, 1>;

// The parameters of a model with S states and F features.
struct HmmParameters {
  Eigen::VectorXd initial;     // S: P(y_0 = s)
  Eigen::MatrixXd transition;  // S x S: row r is P(y_t = . | y_{t-1} = r)
  Eigen::MatrixXd mean;        // S x F: Gaussian mean, Bernoulli or
                               // categorical p
  Eigen::MatrixXd variance;    // S x F: Gaussian variance; unused (0) for
                               // the other kinds
};

// Floors that keep estimates away from degenerate values.
struct FitOptions {
  // Smallest Gaussian variance (features are scaled to unit variance).
  double variance_floor = 1e-2;
  // Smallest initial or transition probability.
  double probability_floor = 1e-6;
  // Bernoulli p is kept within [bernoulli_floor, 1 - bernoulli_floor]; a
  // categorical p is at least bernoulli_floor before its group is
  // renormalised.
  double bernoulli_floor = 1e-3;
};

// Scaled forward-backward quantities of one sequence (Rabiner's alpha-hat,
// beta-hat): alpha_hat(t, s) = P(y_t = s | x_0..t) and
// log P(x_0..t) = sum of log_scale[0..t].
struct ForwardBackward {
  Eigen::MatrixXd alpha_hat;  // T x S, rows sum to 1
  Eigen::MatrixXd beta_hat;   // T x S, scaled by the same factors
  Eigen::VectorXd log_scale;  // T
  double log_likelihood = 0;  // log P(x_0..T-1)
};

// Sufficient statistics of the E-step, accumulated over sequences.
struct SufficientStats {
  Eigen::VectorXd initial;     // S: expected first states
  Eigen::MatrixXd transition;  // S x S: expected transitions
  Eigen::VectorXd occupancy;   // S: expected steps in each state
  Eigen::MatrixXd sum_x;       // S x F: expected sum of x
  Eigen::MatrixXd sum_xx;      // S x F: expected sum of x^2
  double log_likelihood = 0;   // of the parameters that made the stats
  long steps = 0;
};

// An immutable model; cheap to copy. Safe for concurrent use.
class HmmModel {
 public:
  // Validates `params` against `kinds` (1 to kMaxStates states; a
  // kCategoricalNext only after a categorical member): matching shapes,
  // finite values, probability rows that are positive and sum to 1 (within
  // 1e-3), positive Gaussian variances, Bernoulli p in (0, 1), categorical
  // p in (0, 1] summing to 1 over each group. InvalidArgument naming the
  // parameter otherwise.
  [[nodiscard]] static absl::StatusOr<HmmModel> Create(
      std::vector<EmissionKind> kinds, HmmParameters params);

  // Maximum-likelihood parameters from labelled steps (see LabelledStats).
  [[nodiscard]] static absl::StatusOr<HmmModel> FitFromLabels(
      int num_states, std::vector<EmissionKind> kinds,
      const std::vector<const FeatureMatrix*>& sequences,
      const std::vector<const Labels*>& states, const FitOptions& options);

  int num_states() const { return static_cast<int>(params_.initial.size()); }
  int num_features() const { return static_cast<int>(kinds_.size()); }
  const std::vector<EmissionKind>& kinds() const { return kinds_; }
  const HmmParameters& parameters() const { return params_; }

  // log b_s(x) for the F values at `x`; non-finite values count as missing
  // and contribute nothing.
  double LogEmission(const float* x, int state) const;
  // T x S matrix of log b_s(x_t) for the rows of `x` (F columns).
  Eigen::MatrixXd LogEmissions(const FeatureMatrix& x) const;

  // Scaled forward and backward passes over log emissions (T >= 1 rows).
  ForwardBackward ForwardBackwardPass(const Eigen::MatrixXd& log_b) const;
  // Forward pass only: fills alpha_hat, log_scale and log_likelihood.
  ForwardBackward Forward(const Eigen::MatrixXd& log_b) const;
  // Most likely state path and its joint log probability log P(x, path).
  Labels Viterbi(const Eigen::MatrixXd& log_b, double* log_prob) const;

  // Online filtering: the normalised forward vector and log P(x_0..t).
  struct Filter {
    StateVector alpha;  // empty before the first step
    double log_likelihood = 0;
  };
  Filter NewFilter() const { return Filter{}; }
  // Consumes x_t; O(S^2 + S F), no allocation.
  void FilterStep(const float* x, Filter* filter) const;

  // E-step: adds the expected statistics of `x` to `stats` (zeroed by
  // EmptyStats()).
  void Accumulate(const FeatureMatrix& x, SufficientStats* stats) const;
  SufficientStats EmptyStats() const;
  // M-step: the model that maximises the expected log-likelihood of `stats`
  // within the floors of `options`.
  [[nodiscard]] absl::StatusOr<HmmModel> Maximize(
      const SufficientStats& stats, const FitOptions& options) const;

 private:
  HmmModel(std::vector<EmissionKind> kinds, HmmParameters params);
  void Precompute();

  std::vector<EmissionKind> kinds_;
  HmmParameters params_;
  std::vector<std::pair<int, int>> groups_;
  using RowMatrix =
      Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  // log b_s(x) = log_norm_(s) + sum_j (quad_(s,j) x_j + lin_(s,j)) x_j, and
  // log_norm_(s) = sum_j constant_(s,j) (subtracted for a missing x_j).
  Eigen::VectorXd log_norm_;
  RowMatrix quad_, lin_, constant_;
  Eigen::MatrixXd log_transition_;
  Eigen::VectorXd log_initial_;
};

// The hard-assignment statistics of labelled steps: states[i][t] in
// [0, num_states) is the state of step t of sequence i, or -1 to leave the
// step out. A state without steps takes the statistics of all the steps.
// InvalidArgument if there is no step at all or shapes disagree.
[[nodiscard]] absl::StatusOr<SufficientStats> LabelledStats(
    int num_states, const std::vector<EmissionKind>& kinds,
    const std::vector<const FeatureMatrix*>& sequences,
    const std::vector<const Labels*>& states);

// log(alpha_t(s)) = log P(x_0..t, y_t = s), unscaled, from `fb`.
Eigen::MatrixXd LogAlpha(const ForwardBackward& fb);
// log(beta_t(s)) = log P(x_t+1..T-1 | y_t = s), unscaled, from `fb`.
Eigen::MatrixXd LogBeta(const ForwardBackward& fb);
// gamma(t, s) = P(y_t = s | x_0..T-1).
Eigen::MatrixXd Posteriors(const ForwardBackward& fb);

}  // namespace wentwrong::hmm
