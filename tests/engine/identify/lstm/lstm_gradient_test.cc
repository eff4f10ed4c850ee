// Backpropagation through time against central finite differences of the
// loss, in double precision through the same templated code the trainer
// runs in float; and the recurrent matrix kernel against Eigen's product.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include "engine/identify/lstm/lstm_kernels.h"
#include "engine/identify/lstm/lstm_network.h"
#include "engine/identify/lstm/lstm_params.h"

namespace wentwrong::lstm {
namespace {

// A packed slice of three sequences of lengths 5, 4 and 2 with random
// inputs, labels and row weights.
struct Slice {
  PackedLayout layout;
  std::vector<double> x;
  std::vector<int> labels;
  std::vector<double> row_weight;
};

Slice MakeSlice(const LstmShape& s, std::mt19937_64& rng) {
  Slice slice;
  BuildLayout({5, 4, 2}, &slice.layout);
  const int rows = slice.layout.rows();
  std::normal_distribution<double> normal(0, 1);
  for (int k = 0; k < rows * s.input; ++k) slice.x.push_back(normal(rng));
  for (int r = 0; r < rows; ++r) {
    slice.labels.push_back(static_cast<int>(rng() % s.classes));
    slice.row_weight.push_back(0.05 + 0.1 * (r % 3));
  }
  return slice;
}

// The loss of `p` on the slice, and its gradient in *grad if not null.
double Loss(const LstmParams<double>& p, const Slice& slice,
            LstmParams<double>* grad) {
  const LstmShape& s = p.shape();
  std::vector<double> w_hh_t(static_cast<size_t>(s.hidden) * 4 * s.hidden);
  MapMatrix<double>(w_hh_t.data(), s.hidden, 4 * s.hidden) =
      p.weight_hh().transpose();
  Workspace<double> ws;
  ws.Resize(s, slice.layout.rows(), slice.layout.active[0],
            /*for_backward=*/true);
  std::copy(slice.x.begin(), slice.x.end(), ws.x.begin());
  Forward(p, w_hh_t.data(), slice.layout, &ws);
  LstmParams<double> scratch(s);
  return Backward(p, slice.layout, slice.labels.data(), slice.row_weight.data(),
                  &ws, grad != nullptr ? grad : &scratch);
}

TEST(LstmGradientTest, BackwardMatchesFiniteDifferencesForEveryParameter) {
  const LstmShape shape{3, 4, 3};
  std::mt19937_64 rng(5);
  LstmParams<double> p(shape);
  std::uniform_real_distribution<double> init(-0.8, 0.8);
  for (double& v : p.data()) v = init(rng);
  const Slice slice = MakeSlice(shape, rng);

  LstmParams<double> grad(shape);
  const double loss = Loss(p, slice, &grad);
  EXPECT_GT(loss, 0);

  constexpr double kStep = 1e-6;
  for (int g = 0; g < kNumGroups; ++g) {
    const Group group = static_cast<Group>(g);
    const std::array<int, 2> dims = GroupDims(shape, group);
    double max_abs = 0;
    for (int k = 0; k < dims[0] * dims[1]; ++k) {
      double& v = p.group(group)[k];
      const double saved = v;
      v = saved + kStep;
      const double up = Loss(p, slice, nullptr);
      v = saved - kStep;
      const double down = Loss(p, slice, nullptr);
      v = saved;
      const double numeric = (up - down) / (2 * kStep);
      const double analytic = grad.group(group)[k];
      max_abs = std::max(max_abs, std::abs(analytic));
      EXPECT_NEAR(analytic, numeric, 1e-7 + 1e-5 * std::abs(numeric))
          << kGroupNames[g] << "[" << k << "]";
    }
    EXPECT_GT(max_abs, 1e-4) << kGroupNames[g] << " has no gradient at all";
  }
}

TEST(LstmGradientTest, BackwardAddsToTheGradientBuffer) {
  const LstmShape shape{3, 4, 3};
  std::mt19937_64 rng(6);
  LstmParams<double> p(shape);
  for (size_t k = 0; k < p.data().size(); ++k) {
    p.data()[k] = 0.3 * std::sin(static_cast<double>(k));
  }
  const Slice slice = MakeSlice(shape, rng);
  LstmParams<double> once(shape), twice(shape);
  Loss(p, slice, &once);
  Loss(p, slice, &twice);
  Loss(p, slice, &twice);
  for (size_t k = 0; k < once.data().size(); ++k) {
    EXPECT_NEAR(twice.data()[k], 2 * once.data()[k], 1e-12);
  }
}

TEST(LstmKernelTest, GemmAccMatchesEigenForEveryTileAndTail) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<float> u(-1, 1);
  for (int rows : {1, 2, 3, 4, 5, 6, 7, 8, 11, 13}) {
    for (int n : {1, 7, 16, 40, 64, 80, 256}) {
      const int depth = 9;
      MatrixRM<float> a(rows, depth), w(depth, n), out(rows, n);
      a = a.unaryExpr([&](float) { return u(rng); });
      w = w.unaryExpr([&](float) { return u(rng); });
      out = out.unaryExpr([&](float) { return u(rng); });
      const MatrixRM<float> want = out + a * w;
      GemmAcc(rows, depth, n, a.data(), w.data(), out.data());
      EXPECT_LT((out - want).cwiseAbs().maxCoeff(), 1e-5)
          << "rows " << rows << " n " << n;
    }
  }
}

TEST(LstmKernelTest, PackedLayoutPutsRunningSequencesFirst) {
  PackedLayout layout;
  BuildLayout({4, 2, 2, 1}, &layout);
  EXPECT_EQ(layout.steps(), 4);
  EXPECT_EQ(layout.active, (std::vector<int>{4, 3, 1, 1}));
  EXPECT_EQ(layout.offset, (std::vector<int>{0, 4, 7, 8, 9}));
  EXPECT_EQ(layout.rows(), 9);
}

}  // namespace
}  // namespace wentwrong::lstm
