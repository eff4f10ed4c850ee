// The CRF's inference and objective against brute-force enumeration and
// finite differences on small random models.
#include "engine/identify/crf/crf_model.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include "engine/identify/crf/crf_objective.h"

namespace wentwrong::crf {
namespace {

// A random chain: T steps, each with 1..3 active attributes out of A.
struct Chain {
  int T = 0;
  std::vector<int32_t> step_begin{0};
  std::vector<int32_t> attrs;
};

Chain RandomChain(std::mt19937& rng, int T, int A) {
  Chain c;
  c.T = T;
  std::uniform_int_distribution<int> count(1, 3), attr(0, A - 1);
  for (int t = 0; t < T; ++t) {
    const int n = count(rng);
    for (int k = 0; k < n; ++k) c.attrs.push_back(attr(rng));
    c.step_begin.push_back(static_cast<int32_t>(c.attrs.size()));
  }
  return c;
}

std::vector<double> RandomWeights(std::mt19937& rng, const CrfShape& shape,
                                  double spread) {
  std::uniform_real_distribution<double> u(-spread, spread);
  std::vector<double> w(shape.size());
  for (double& v : w) v = u(rng);
  return w;
}

// Calls f(y, log score) for every labelling of a chain.
template <typename F>
void Enumerate(int T, int L, const double* trans, const double* score, F f) {
  std::vector<int32_t> y(T, 0);
  while (true) {
    f(y, PathScore(trans, T, L, score, y.data()));
    int t = 0;
    while (t < T && ++y[t] == L) y[t++] = 0;
    if (t == T) return;
  }
}

class CrfModelTest : public ::testing::TestWithParam<int> {};

TEST_P(CrfModelTest, MarginalsViterbiAndLogZMatchEnumeration) {
  const int L = GetParam();
  std::mt19937 rng(7 + L);
  const CrfShape shape{L, 6};
  for (int T = 1; T <= 5; ++T) {
    const Chain c = RandomChain(rng, T, shape.num_attributes);
    const std::vector<double> w = RandomWeights(rng, shape, 2.0);
    const double* trans = w.data() + shape.trans_offset();
    Workspace ws;
    ws.Resize(T, L);
    StateScores(w.data(), L, T, c.step_begin.data(), c.attrs.data(),
                ws.score.data());
    std::vector<double> m(L * L);
    const double top = ExpTransitions(trans, L, m.data());
    const double log_z = ForwardBackward(m.data(), top, T, L, ws);
    std::vector<double> marg(T * L);
    Marginals(T, L, ws, marg.data());

    double z = 0, best = -1e300;
    std::vector<double> brute(T * L, 0.0);
    std::vector<int32_t> argbest;
    Enumerate(T, L, trans, ws.score.data(),
              [&](const std::vector<int32_t>& y, double s) {
                z += std::exp(s);
                for (int t = 0; t < T; ++t) brute[t * L + y[t]] += std::exp(s);
                if (s > best) best = s, argbest = y;
              });
    EXPECT_NEAR(log_z, std::log(z), 1e-10) << "T=" << T;
    for (int k = 0; k < T * L; ++k) EXPECT_NEAR(marg[k], brute[k] / z, 1e-10);

    std::vector<int32_t> path(T);
    const double vscore = Viterbi(trans, T, L, ws, path.data());
    EXPECT_NEAR(vscore, best, 1e-10);
    EXPECT_EQ(path, argbest) << "T=" << T;
  }
}

TEST_P(CrfModelTest, FilteringEqualsBruteForcePrefixMarginals) {
  const int L = GetParam();
  std::mt19937 rng(11 + L);
  const CrfShape shape{L, 5};
  const int T = 5;
  const Chain c = RandomChain(rng, T, shape.num_attributes);
  const std::vector<double> w = RandomWeights(rng, shape, 2.0);
  const double* trans = w.data() + shape.trans_offset();
  std::vector<double> score(T * L);
  StateScores(w.data(), L, T, c.step_begin.data(), c.attrs.data(),
              score.data());
  std::vector<double> alpha(L), next(L);
  for (int t = 0; t < T; ++t) {
    FilterStep(trans, score.data() + t * L, L, t == 0 ? nullptr : alpha.data(),
               next.data());
    alpha.swap(next);
    // P(y_t | x_0..t): the last marginal of the chain cut after step t.
    std::vector<double> brute(L, 0.0);
    double z = 0;
    Enumerate(t + 1, L, trans, score.data(),
              [&](const std::vector<int32_t>& y, double s) {
                z += std::exp(s);
                brute[y[t]] += std::exp(s);
              });
    for (int y = 0; y < L; ++y) {
      EXPECT_NEAR(std::exp(alpha[y]), brute[y] / z, 1e-10);
    }
  }
}

// Exercises both the specialised (2..6, 8) and the runtime label kernels.
INSTANTIATE_TEST_SUITE_P(Labels, CrfModelTest,
                         ::testing::Values(2, 3, 4, 7, 8));

TEST(CrfModelTest, LargeScoresDoNotOverflow) {
  const int L = 3, T = 4;
  const CrfShape shape{L, 2};
  std::vector<double> w(shape.size(), 0.0);
  for (int y = 0; y < L; ++y) w[y] = 800.0 * (y + 1);  // attribute 0
  for (int k = 0; k < L * L; ++k) w[shape.trans_offset() + k] = 900.0 - k;
  std::vector<int32_t> step_begin{0, 1, 2, 3, 4}, attrs{0, 0, 1, 0};
  Workspace ws;
  ws.Resize(T, L);
  StateScores(w.data(), L, T, step_begin.data(), attrs.data(), ws.score.data());
  std::vector<double> m(L * L);
  const double top =
      ExpTransitions(w.data() + shape.trans_offset(), L, m.data());
  const double log_z = ForwardBackward(m.data(), top, T, L, ws);
  EXPECT_TRUE(std::isfinite(log_z));
  std::vector<double> marg(T * L);
  Marginals(T, L, ws, marg.data());
  for (int t = 0; t < T; ++t) {
    double sum = 0;
    for (int y = 0; y < L; ++y) sum += marg[t * L + y];
    EXPECT_NEAR(sum, 1.0, 1e-12);
  }
}

TEST(CrfModelTest, ExtremeWeightsMatchLogSpaceEnumeration) {
  // Weights of hundreds of nats: every exp-space quantity would overflow
  // without the shifts and the scaling.
  const int L = 3, T = 5;
  const CrfShape shape{L, 4};
  std::mt19937 rng(21);
  const Chain c = RandomChain(rng, T, shape.num_attributes);
  const std::vector<double> w = RandomWeights(rng, shape, 400.0);
  const double* trans = w.data() + shape.trans_offset();
  Workspace ws;
  ws.Resize(T, L);
  StateScores(w.data(), L, T, c.step_begin.data(), c.attrs.data(),
              ws.score.data());
  std::vector<double> m(L * L);
  const double top = ExpTransitions(trans, L, m.data());
  const double log_z = ForwardBackward(m.data(), top, T, L, ws);
  std::vector<double> scores;
  std::vector<std::vector<int32_t>> paths;
  Enumerate(T, L, trans, ws.score.data(),
            [&](const std::vector<int32_t>& y, double s) {
              scores.push_back(s);
              paths.push_back(y);
            });
  const double best = *std::max_element(scores.begin(), scores.end());
  double z = 0;
  for (double s : scores) z += std::exp(s - best);
  EXPECT_NEAR(log_z, best + std::log(z), 1e-9 * std::abs(log_z));
  std::vector<double> marg(T * L), brute(T * L, 0.0);
  Marginals(T, L, ws, marg.data());
  for (size_t k = 0; k < scores.size(); ++k) {
    for (int t = 0; t < T; ++t) {
      brute[t * L + paths[k][t]] += std::exp(scores[k] - best) / z;
    }
  }
  for (int k = 0; k < T * L; ++k) EXPECT_NEAR(marg[k], brute[k], 1e-9);
  std::vector<double> scratch(2 * T * L), log_marg(T * L);
  EXPECT_NEAR(LogSpaceMarginals(trans, ws.score.data(), T, L, scratch.data(),
                                log_marg.data()),
              best + std::log(z), 1e-9 * std::abs(log_z));
  for (int k = 0; k < T * L; ++k) EXPECT_NEAR(log_marg[k], brute[k], 1e-9);
}

TEST(CrfModelTest, LogSpaceSurvivesWhatExpSpaceCannot) {
  // Label 1 wins every step by 2000 nats but every transition into or out
  // of it costs 800: exp(-800) underflows, so the scaled recursions break
  // down; the log-space ones do not.
  const int L = 2, T = 4;
  const double trans[] = {0.0, -800.0, -800.0, -800.0};
  std::vector<double> score(T * L);
  for (int t = 0; t < T; ++t) score[t * L + 1] = 2000.0;
  std::vector<double> scratch(2 * T * L), marg(T * L);
  const double log_z =
      LogSpaceMarginals(trans, score.data(), T, L, scratch.data(), marg.data());
  EXPECT_NEAR(log_z, T * 2000.0 - (T - 1) * 800.0, 1e-6);
  for (int t = 0; t < T; ++t) EXPECT_NEAR(marg[t * L + 1], 1.0, 1e-12);
  std::vector<double> alpha(L), next(L);
  for (int t = 0; t < T; ++t) {
    FilterStep(trans, score.data() + t * L, L, t == 0 ? nullptr : alpha.data(),
               next.data());
    alpha.swap(next);
    EXPECT_NEAR(std::exp(alpha[1]), 1.0, 1e-12);
  }
}

AttributeSequences RandomData(std::mt19937& rng, int L, int A, int sequences) {
  AttributeSequences d;
  d.num_labels = L;
  d.num_attributes = A;
  d.seq_begin.push_back(0);
  d.step_begin.push_back(0);
  std::uniform_int_distribution<int> len(1, 6), label(0, L - 1);
  for (int s = 0; s < sequences; ++s) {
    const int T = len(rng);
    const Chain c = RandomChain(rng, T, A);
    for (int t = 0; t < T; ++t) {
      for (int k = c.step_begin[t]; k < c.step_begin[t + 1]; ++k) {
        d.attrs.push_back(c.attrs[k]);
      }
      d.step_begin.push_back(static_cast<int32_t>(d.attrs.size()));
      d.labels.push_back(label(rng));
    }
    d.seq_begin.push_back(static_cast<int32_t>(d.labels.size()));
    d.max_length = std::max(d.max_length, T);
  }
  return d;
}

class CrfGradientTest : public ::testing::TestWithParam<int> {};

TEST_P(CrfGradientTest, GradientMatchesFiniteDifferences) {
  std::mt19937 rng(3);
  const AttributeSequences data = RandomData(rng, GetParam(), 5, 6);
  CrfObjective objective(data, {.c2 = 0.3, .threads = 1});
  std::vector<double> w = RandomWeights(rng, objective.shape(), 1.0);
  std::vector<double> grad(w.size()), scratch(w.size());
  objective.Evaluate(w.data(), grad.data());
  const double h = 1e-5;
  for (size_t k = 0; k < w.size(); ++k) {
    const double keep = w[k];
    w[k] = keep + h;
    const double up = objective.Evaluate(w.data(), scratch.data());
    w[k] = keep - h;
    const double down = objective.Evaluate(w.data(), scratch.data());
    w[k] = keep;
    EXPECT_NEAR(grad[k], (up - down) / (2 * h), 1e-6) << "weight " << k;
  }
}

// 2, 4 and 8 labels take the vector kernels, 3 and 7 the scalar ones.
INSTANTIATE_TEST_SUITE_P(Labels, CrfGradientTest,
                         ::testing::Values(2, 3, 4, 7, 8));

TEST(CrfObjectiveTest, ObjectiveIsRegularisedNegativeLogLikelihood) {
  std::mt19937 rng(5);
  const AttributeSequences data = RandomData(rng, 2, 4, 4);
  CrfObjective objective(data, {.c2 = 0.5, .threads = 1});
  const CrfShape& shape = objective.shape();
  const std::vector<double> w = RandomWeights(rng, shape, 1.0);
  std::vector<double> grad(w.size());
  const double f = objective.Evaluate(w.data(), grad.data());
  double nll = 0, norm2 = 0;
  for (double v : w) norm2 += v * v;
  for (int s = 0; s < data.num_sequences(); ++s) {
    const int first = data.seq_begin[s], T = data.seq_begin[s + 1] - first;
    std::vector<double> score(T * 2);
    StateScores(w.data(), 2, T, data.step_begin.data() + first,
                data.attrs.data(), score.data());
    double z = 0;
    Enumerate(
        T, 2, w.data() + shape.trans_offset(), score.data(),
        [&](const std::vector<int32_t>&, double sc) { z += std::exp(sc); });
    nll += std::log(z) - PathScore(w.data() + shape.trans_offset(), T, 2,
                                   score.data(), data.labels.data() + first);
  }
  EXPECT_NEAR(objective.last_nll(), nll, 1e-9);
  EXPECT_NEAR(f, nll + 0.5 * norm2, 1e-9);
}

TEST(CrfObjectiveTest, ThreadsGiveTheSameObjectiveAndGradient) {
  std::mt19937 rng(9);
  const AttributeSequences data = RandomData(rng, 4, 8, 40);
  CrfObjective one(data, {.c2 = 1.0, .threads = 1});
  CrfObjective two(data, {.c2 = 1.0, .threads = 2});
  const std::vector<double> w = RandomWeights(rng, one.shape(), 1.0);
  std::vector<double> g1(w.size()), g2(w.size());
  EXPECT_NEAR(one.Evaluate(w.data(), g1.data()),
              two.Evaluate(w.data(), g2.data()), 1e-9);
  for (size_t k = 0; k < w.size(); ++k) EXPECT_NEAR(g1[k], g2[k], 1e-9);
  EXPECT_EQ(one.confusion(), two.confusion());
}

TEST(CrfObjectiveTest, MacroF1) {
  // gold 0: 3 right, 1 as class 1; gold 1: 2 right; class 2 absent.
  const std::vector<int64_t> confusion{3, 1, 0, 0, 2, 0, 0, 0, 0};
  const double f0 = 2.0 * 3 / (4 + 3), f1 = 2.0 * 2 / (2 + 3);
  EXPECT_NEAR(MacroF1(confusion, 3), (f0 + f1) / 2, 1e-12);
  EXPECT_EQ(MacroF1(std::vector<int64_t>(4, 0), 2), 0.0);
}

}  // namespace
}  // namespace wentwrong::crf
