#include "engine/identify/hmm/hmm_model.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <random>
#include <vector>

namespace wentwrong::hmm {
namespace {

using Kinds = std::vector<EmissionKind>;
constexpr EmissionKind kG = EmissionKind::kGaussian;
constexpr EmissionKind kB = EmissionKind::kBernoulli;

// Two states, two Gaussian features and one Bernoulli feature.
HmmParameters TinyParameters() {
  HmmParameters p;
  p.initial = Eigen::Vector2d(0.7, 0.3);
  p.transition.resize(2, 2);
  p.transition << 0.8, 0.2, 0.35, 0.65;
  p.mean.resize(2, 3);
  p.mean << 0.0, 1.0, 0.2, 1.5, -0.5, 0.9;
  p.variance.resize(2, 3);
  p.variance << 1.0, 0.5, 0.0, 2.0, 0.8, 0.0;
  return p;
}

FeatureMatrix TinySequence() {
  FeatureMatrix x(4, 3);
  x << 0.1, 0.9, 0, 1.2, -0.4, 1, 1.9, 0.0, 1, -0.3, 1.1, 0;
  return x;
}

// Emission density computed directly from the formulas.
double Density(const HmmParameters& p, const Kinds& kinds, const float* x,
               int s) {
  double d = 1;
  for (size_t j = 0; j < kinds.size(); ++j) {
    const double m = p.mean(s, j);
    if (kinds[j] == kB) {
      d *= x[j] == 1 ? m : 1 - m;
    } else {
      const double v = p.variance(s, j);
      d *= std::exp(-0.5 * (x[j] - m) * (x[j] - m) / v) /
           std::sqrt(2 * std::numbers::pi * v);
    }
  }
  return d;
}

// P(x_from..x_to, y_from..y_to = path), starting from `start` weights.
double PathWeight(const HmmParameters& p, const Kinds& kinds,
                  const FeatureMatrix& x, int from, const std::vector<int>& y,
                  double start) {
  double w = start * Density(p, kinds, x.row(from).data(), y[0]);
  for (size_t i = 1; i < y.size(); ++i) {
    w *= p.transition(y[i - 1], y[i]) *
         Density(p, kinds, x.row(from + i).data(), y[i]);
  }
  return w;
}

// Every state path of length n over two states.
std::vector<std::vector<int>> AllPaths(int n) {
  std::vector<std::vector<int>> out;
  for (int mask = 0; mask < (1 << n); ++mask) {
    std::vector<int> y(n);
    for (int i = 0; i < n; ++i) y[i] = (mask >> i) & 1;
    out.push_back(y);
  }
  return out;
}

class TinyModelTest : public ::testing::Test {
 protected:
  void SetUp() override {
    absl::StatusOr<HmmModel> model = HmmModel::Create(kinds_, params_);
    ASSERT_TRUE(model.ok()) << model.status();
    model_.emplace(*model);
  }
  const Kinds kinds_ = {kG, kG, kB};
  const HmmParameters params_ = TinyParameters();
  const FeatureMatrix x_ = TinySequence();
  std::optional<HmmModel> model_;
};

TEST_F(TinyModelTest, EmissionsMatchTheFormulas) {
  const Eigen::MatrixXd log_b = model_->LogEmissions(x_);
  for (int t = 0; t < 4; ++t) {
    for (int s = 0; s < 2; ++s) {
      EXPECT_NEAR(log_b(t, s),
                  std::log(Density(params_, kinds_, x_.row(t).data(), s)),
                  1e-9);
    }
  }
}

TEST_F(TinyModelTest, ForwardMatchesEnumeration) {
  const ForwardBackward fb =
      model_->ForwardBackwardPass(model_->LogEmissions(x_));
  const Eigen::MatrixXd log_alpha = LogAlpha(fb);
  double total = 0;
  for (const auto& y : AllPaths(4)) {
    total += PathWeight(params_, kinds_, x_, 0, y, params_.initial(y[0]));
  }
  EXPECT_NEAR(fb.log_likelihood, std::log(total), 1e-9);
  for (int t = 0; t < 4; ++t) {
    for (int s = 0; s < 2; ++s) {
      double alpha = 0;  // P(x_0..t, y_t = s)
      for (const auto& y : AllPaths(t + 1)) {
        if (y[t] != s) continue;
        alpha += PathWeight(params_, kinds_, x_, 0, y, params_.initial(y[0]));
      }
      EXPECT_NEAR(log_alpha(t, s), std::log(alpha), 1e-9) << t << "," << s;
      EXPECT_NEAR(fb.alpha_hat.row(t).sum(), 1.0, 1e-12);
    }
  }
}

TEST_F(TinyModelTest, BackwardMatchesEnumeration) {
  const ForwardBackward fb =
      model_->ForwardBackwardPass(model_->LogEmissions(x_));
  const Eigen::MatrixXd log_beta = LogBeta(fb);
  for (int s = 0; s < 2; ++s) EXPECT_NEAR(log_beta(3, s), 0.0, 1e-12);
  for (int t = 0; t < 3; ++t) {
    for (int s = 0; s < 2; ++s) {
      double beta = 0;  // P(x_t+1..3 | y_t = s)
      for (const auto& y : AllPaths(3 - t)) {
        beta += PathWeight(params_, kinds_, x_, t + 1, y,
                           params_.transition(s, y[0]));
      }
      EXPECT_NEAR(log_beta(t, s), std::log(beta), 1e-9) << t << "," << s;
    }
  }
}

TEST_F(TinyModelTest, PosteriorsMatchEnumeration) {
  const Eigen::MatrixXd gamma =
      Posteriors(model_->ForwardBackwardPass(model_->LogEmissions(x_)));
  Eigen::MatrixXd want = Eigen::MatrixXd::Zero(4, 2);
  double total = 0;
  for (const auto& y : AllPaths(4)) {
    const double w =
        PathWeight(params_, kinds_, x_, 0, y, params_.initial(y[0]));
    total += w;
    for (int t = 0; t < 4; ++t) want(t, y[t]) += w;
  }
  EXPECT_TRUE(gamma.isApprox(want / total, 1e-9)) << gamma << "\n" << want;
}

TEST_F(TinyModelTest, ViterbiMatchesEnumeration) {
  double best = -1;
  std::vector<int> best_path;
  for (const auto& y : AllPaths(4)) {
    const double w =
        PathWeight(params_, kinds_, x_, 0, y, params_.initial(y[0]));
    if (w > best) best = w, best_path = y;
  }
  double log_prob = 0;
  const Labels path = model_->Viterbi(model_->LogEmissions(x_), &log_prob);
  EXPECT_EQ(path, best_path);
  EXPECT_NEAR(log_prob, std::log(best), 1e-9);
}

TEST_F(TinyModelTest, FilteringMatchesTheForwardPass) {
  const ForwardBackward fb = model_->Forward(model_->LogEmissions(x_));
  HmmModel::Filter filter = model_->NewFilter();
  for (int t = 0; t < 4; ++t) {
    model_->FilterStep(x_.row(t).data(), &filter);
    const Eigen::VectorXd alpha = filter.alpha;
    EXPECT_TRUE(alpha.isApprox(fb.alpha_hat.row(t).transpose(), 1e-12));
  }
  EXPECT_NEAR(filter.log_likelihood, fb.log_likelihood, 1e-9);
}

TEST_F(TinyModelTest, MissingValuesAreLeftOut) {
  const float full[3] = {0.1f, 0.9f, 0.0f};
  const float missing[3] = {0.1f, NAN, 0.0f};
  Kinds two = {kG, kB};
  HmmParameters p = params_;
  p.mean = Eigen::MatrixXd(2, 2);
  p.mean << 0.0, 0.2, 1.5, 0.9;
  p.variance = Eigen::MatrixXd(2, 2);
  p.variance << 1.0, 0.0, 2.0, 0.0;
  const HmmModel without = *HmmModel::Create(two, p);
  const float reduced[2] = {0.1f, 0.0f};
  EXPECT_NEAR(model_->LogEmission(missing, 1), without.LogEmission(reduced, 1),
              1e-9);
  EXPECT_NE(model_->LogEmission(full, 1), model_->LogEmission(missing, 1));
}

// One Gaussian feature and a categorical group of three members.
HmmParameters GroupParameters() {
  HmmParameters p;
  p.initial = Eigen::Vector2d(0.5, 0.5);
  p.transition.resize(2, 2);
  p.transition << 0.9, 0.1, 0.2, 0.8;
  p.mean.resize(2, 4);
  p.mean << 0.0, 0.7, 0.2, 0.1, 1.0, 0.1, 0.3, 0.6;
  p.variance.resize(2, 4);
  p.variance << 1.0, 0, 0, 0, 2.0, 0, 0, 0;
  return p;
}

const Kinds kGroupKinds = {kG, EmissionKind::kCategoricalFirst,
                           EmissionKind::kCategoricalNext,
                           EmissionKind::kCategoricalNext};

TEST(CategoricalTest, EmitsTheActiveMembersProbability) {
  const HmmParameters p = GroupParameters();
  const HmmModel model = *HmmModel::Create(kGroupKinds, p);
  const float x[4] = {0.5f, 0.0f, 0.0f, 1.0f};
  for (int s = 0; s < 2; ++s) {
    const double gauss =
        -0.5 * (0.5 - p.mean(s, 0)) * (0.5 - p.mean(s, 0)) / p.variance(s, 0) -
        0.5 * std::log(2 * std::numbers::pi * p.variance(s, 0));
    EXPECT_NEAR(model.LogEmission(x, s), gauss + std::log(p.mean(s, 3)), 1e-9);
  }
  EXPECT_EQ(CategoricalGroups(kGroupKinds),
            (std::vector<std::pair<int, int>>{{1, 4}}));
}

TEST(CategoricalTest, GroupsAreValidatedAndStayNormalised) {
  HmmParameters bad = GroupParameters();
  bad.mean(1, 2) = 0.5;
  absl::Status s = HmmModel::Create(kGroupKinds, bad).status();
  EXPECT_NE(s.message().find("mean[1][1..3] sums to"), std::string::npos) << s;
  const Kinds orphan = {kG, EmissionKind::kCategoricalNext, kB, kB};
  s = HmmModel::Create(orphan, GroupParameters()).status();
  EXPECT_NE(s.message().find("feature 1 continues"), std::string::npos) << s;

  // The labelled fit gives the member frequencies, floored and renormalised.
  FeatureMatrix x(4, 4);
  x << 0, 1, 0, 0, 1, 1, 0, 0, 2, 0, 1, 0, 3, 1, 0, 0;
  const Labels y = {0, 0, 0, 0};
  const FitOptions options;
  const HmmModel model =
      *HmmModel::FitFromLabels(1, kGroupKinds, {&x}, {&y}, options);
  const Eigen::MatrixXd& mean = model.parameters().mean;
  const double total = 0.75 + 0.25 + options.bernoulli_floor;
  EXPECT_NEAR(mean(0, 1), 0.75 / total, 1e-12);
  EXPECT_NEAR(mean(0, 2), 0.25 / total, 1e-12);
  EXPECT_NEAR(mean(0, 3), options.bernoulli_floor / total, 1e-12);
}

TEST(HmmModelCreateTest, RefusesInconsistentParameters) {
  const Kinds kinds = {kG, kG, kB};
  HmmParameters bad_row = TinyParameters();
  bad_row.transition(1, 0) = 0.5;
  absl::Status s = HmmModel::Create(kinds, bad_row).status();
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("transition row 1"), std::string::npos) << s;

  HmmParameters bad_shape = TinyParameters();
  bad_shape.mean.resize(2, 2);
  s = HmmModel::Create(kinds, bad_shape).status();
  EXPECT_NE(s.message().find("mean has shape 2x2"), std::string::npos) << s;

  HmmParameters bad_var = TinyParameters();
  bad_var.variance(0, 1) = 0;
  s = HmmModel::Create(kinds, bad_var).status();
  EXPECT_NE(s.message().find("variance[0][1]"), std::string::npos) << s;

  HmmParameters bad_p = TinyParameters();
  bad_p.mean(1, 2) = 1.0;
  s = HmmModel::Create(kinds, bad_p).status();
  EXPECT_NE(s.message().find("mean[1][2]"), std::string::npos) << s;
}

// Samples `count` sequences of `length` steps from `model`, with their
// state paths.
void Sample(const HmmParameters& p, const Kinds& kinds, int count, int length,
            uint32_t seed, std::vector<FeatureMatrix>* xs,
            std::vector<Labels>* ys) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  std::normal_distribution<double> n(0, 1);
  for (int i = 0; i < count; ++i) {
    FeatureMatrix x(length, kinds.size());
    Labels y(length);
    int s = u(rng) < p.initial(0) ? 0 : 1;
    for (int t = 0; t < length; ++t) {
      if (t > 0) s = u(rng) < p.transition(s, 0) ? 0 : 1;
      y[t] = s;
      for (size_t j = 0; j < kinds.size(); ++j) {
        if (kinds[j] == kB) {
          x(t, j) = u(rng) < p.mean(s, j) ? 1.0f : 0.0f;
        } else if (kinds[j] == kG) {
          x(t, j) = static_cast<float>(p.mean(s, j) +
                                       std::sqrt(p.variance(s, j)) * n(rng));
        }
      }
      for (const auto& [begin, end] : CategoricalGroups(kinds)) {
        double draw = u(rng);
        int member = end - 1;
        for (int j = begin; j < end; ++j) {
          x(t, j) = 0;
          draw -= p.mean(s, j);
          if (draw < 0 && member == end - 1) member = j;
        }
        x(t, member) = 1;
      }
    }
    xs->push_back(std::move(x));
    ys->push_back(std::move(y));
  }
}

// A labelled fit from the true paths with a fraction of the labels flipped.
HmmModel FitFromCorruptedLabels(const Kinds& kinds,
                                const std::vector<FeatureMatrix>& xs,
                                std::vector<Labels> ys, double flip,
                                uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  for (Labels& y : ys) {
    for (int& s : y) {
      if (u(rng) < flip) s = 1 - s;
    }
  }
  std::vector<const FeatureMatrix*> xp;
  std::vector<const Labels*> yp;
  for (size_t i = 0; i < xs.size(); ++i) xp.push_back(&xs[i]);
  for (const Labels& y : ys) yp.push_back(&y);
  absl::StatusOr<HmmModel> model =
      HmmModel::FitFromLabels(2, kinds, xp, yp, FitOptions{});
  EXPECT_TRUE(model.ok()) << model.status();
  return *model;
}

HmmParameters PlantedParameters() {
  HmmParameters p;
  p.initial = Eigen::Vector2d(0.8, 0.2);
  p.transition.resize(2, 2);
  p.transition << 0.95, 0.05, 0.10, 0.90;
  p.mean.resize(2, 4);
  p.mean << 0.0, -1.0, 0.2, 0.5, 2.0, 1.0, 0.8, 0.1;
  p.variance.resize(2, 4);
  p.variance << 1.0, 0.5, 0.0, 0.0, 0.6, 1.5, 0.0, 0.0;
  return p;
}

TEST(BaumWelchTest, NeverLowersTheLikelihood) {
  const Kinds kinds = {kG, kG, kB, kB};
  std::vector<FeatureMatrix> xs;
  std::vector<Labels> ys;
  Sample(PlantedParameters(), kinds, 10, 150, 7, &xs, &ys);
  HmmModel model = FitFromCorruptedLabels(kinds, xs, ys, 0.4, 8);
  double previous = -INFINITY;
  for (int it = 0; it < 25; ++it) {
    SufficientStats stats = model.EmptyStats();
    for (const FeatureMatrix& x : xs) model.Accumulate(x, &stats);
    EXPECT_GE(stats.log_likelihood, previous - 1e-9 * std::abs(previous))
        << "iteration " << it;
    previous = stats.log_likelihood;
    absl::StatusOr<HmmModel> next = model.Maximize(stats, FitOptions{});
    ASSERT_TRUE(next.ok()) << next.status();
    model = *next;
  }
}

TEST(BaumWelchTest, RecoversAPlantedModel) {
  const Kinds kinds = {kG, kG, kB, kB};
  const HmmParameters truth = PlantedParameters();
  std::vector<FeatureMatrix> xs;
  std::vector<Labels> ys;
  Sample(truth, kinds, 30, 200, 11, &xs, &ys);
  HmmModel model = FitFromCorruptedLabels(kinds, xs, ys, 0.3, 12);
  // The corrupted fit is far from the truth...
  const double start_error =
      (model.parameters().transition - truth.transition).cwiseAbs().maxCoeff();
  EXPECT_GT(start_error, 0.2);
  for (int it = 0; it < 100; ++it) {
    SufficientStats stats = model.EmptyStats();
    for (const FeatureMatrix& x : xs) model.Accumulate(x, &stats);
    model = *model.Maximize(stats, FitOptions{});
  }
  // ...and Baum-Welch brings it back.
  const HmmParameters& got = model.parameters();
  EXPECT_LT((got.transition - truth.transition).cwiseAbs().maxCoeff(), 0.03)
      << got.transition;
  for (int s = 0; s < 2; ++s) {
    for (int j = 0; j < 4; ++j) {
      const double tol = kinds[j] == kB ? 0.04 : 0.1;
      EXPECT_NEAR(got.mean(s, j), truth.mean(s, j), tol) << s << "," << j;
      if (kinds[j] == kG) {
        EXPECT_NEAR(got.variance(s, j), truth.variance(s, j),
                    0.15 * truth.variance(s, j))
            << s << "," << j;
      }
    }
  }
}

TEST(BaumWelchTest, RecoversAPlantedCategoricalGroup) {
  const Kinds kinds = kGroupKinds;
  const HmmParameters truth = GroupParameters();
  std::vector<FeatureMatrix> xs;
  std::vector<Labels> ys;
  Sample(truth, kinds, 30, 200, 21, &xs, &ys);
  HmmModel model = FitFromCorruptedLabels(kinds, xs, ys, 0.3, 22);
  double previous = -INFINITY;
  for (int it = 0; it < 100; ++it) {
    SufficientStats stats = model.EmptyStats();
    for (const FeatureMatrix& x : xs) model.Accumulate(x, &stats);
    EXPECT_GE(stats.log_likelihood, previous - 1e-9 * std::abs(previous));
    previous = stats.log_likelihood;
    model = *model.Maximize(stats, FitOptions{});
  }
  const HmmParameters& got = model.parameters();
  EXPECT_LT((got.transition - truth.transition).cwiseAbs().maxCoeff(), 0.03)
      << got.transition;
  EXPECT_LT((got.mean - truth.mean).cwiseAbs().maxCoeff(), 0.06) << got.mean;
}

TEST(FitFromLabelsTest, IsTheLabelledMaximumLikelihood) {
  const Kinds kinds = {kG, kB};
  FeatureMatrix x(5, 2);
  x << 1, 0, 3, 1, 10, 1, 12, 1, 2, 0;
  const Labels y = {0, 0, 1, 1, -1};
  absl::StatusOr<HmmModel> model =
      HmmModel::FitFromLabels(2, kinds, {&x}, {&y}, FitOptions{});
  ASSERT_TRUE(model.ok()) << model.status();
  const HmmParameters& p = model->parameters();
  EXPECT_NEAR(p.mean(0, 0), 2.0, 1e-12);
  EXPECT_NEAR(p.variance(0, 0), 1.0, 1e-12);
  EXPECT_NEAR(p.mean(1, 0), 11.0, 1e-12);
  EXPECT_NEAR(p.mean(0, 1), 0.5, 1e-12);
  EXPECT_NEAR(p.mean(1, 1), 1.0 - FitOptions{}.bernoulli_floor, 1e-12);
  EXPECT_NEAR(p.transition(0, 1), 0.5, 1e-6);
  EXPECT_NEAR(p.transition(1, 0), FitOptions{}.probability_floor, 1e-9);
  EXPECT_NEAR(p.initial(0), 1.0, 1e-5);
}

}  // namespace
}  // namespace wentwrong::hmm
