// Inner loops of the LSTM: the small recurrent matrix product, one step of
// the cell forward and backward, and the row softmax. Templated on the scalar
// so that the gradient check can run the very same code in double precision.
//
// Rows of a gate block are [i | f | g | o], H values each (PyTorch's order):
//   i = σ(W_ii x + b_ii + W_hi h + b_hi)      f = σ(W_if x + ... )
//   g = tanh(W_ig x + ... )                   o = σ(W_io x + ... )
//   c' = f ⊙ c + i ⊙ g                        h' = o ⊙ tanh(c')
// (Hochreiter & Schmidhuber 1997; the paper's equations 1-6.)
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <cmath>

namespace wentwrong::lstm {

template <typename S>
using ArrayMap = Eigen::Map<Eigen::Array<S, Eigen::Dynamic, 1>>;
template <typename S>
using ConstArrayMap = Eigen::Map<const Eigen::Array<S, Eigen::Dynamic, 1>>;

namespace internal {

// out[0..R)[j0 .. j0 + NP packets) += a[0..R) · w[:, same columns], with the
// R x NP accumulators in registers; one load of w feeds R multiply-adds.
template <typename S, int R, int NP>
inline void GemmTile(int depth, int n, int j0, const S* a, const S* w, S* out) {
  using Packet = typename Eigen::internal::packet_traits<S>::type;
  constexpr int kP = Eigen::internal::packet_traits<S>::size;
  Packet acc[R][NP];
  for (int r = 0; r < R; ++r) {
    for (int q = 0; q < NP; ++q) acc[r][q] = Eigen::internal::pset1<Packet>(0);
  }
  for (int k = 0; k < depth; ++k) {
    const S* wk = w + static_cast<long>(k) * n + j0;
    Packet wv[NP];
    for (int q = 0; q < NP; ++q) {
      wv[q] = Eigen::internal::ploadu<Packet>(wk + q * kP);
    }
    for (int r = 0; r < R; ++r) {
      const Packet x =
          Eigen::internal::pset1<Packet>(a[static_cast<long>(r) * depth + k]);
      for (int q = 0; q < NP; ++q) {
        acc[r][q] = Eigen::internal::pmadd(x, wv[q], acc[r][q]);
      }
    }
  }
  for (int r = 0; r < R; ++r) {
    S* o = out + static_cast<long>(r) * n + j0;
    for (int q = 0; q < NP; ++q) {
      Eigen::internal::pstoreu(
          o + q * kP,
          Eigen::internal::padd(Eigen::internal::ploadu<Packet>(o + q * kP),
                                acc[r][q]));
    }
  }
}

// R rows of out += a · w over all n columns: wide tiles, then single
// packets, then scalars.
template <typename S, int R>
inline void GemmRows(int depth, int n, const S* a, const S* w, S* out) {
  constexpr int kP = Eigen::internal::packet_traits<S>::size;
  constexpr int kWide = R <= 4 ? 4 : 2;  // packets per tile
  int j = 0;
  for (; j + kWide * kP <= n; j += kWide * kP) {
    GemmTile<S, R, kWide>(depth, n, j, a, w, out);
  }
  for (; j + kP <= n; j += kP) GemmTile<S, R, 1>(depth, n, j, a, w, out);
  for (; j < n; ++j) {
    for (int r = 0; r < R; ++r) {
      S sum = 0;
      for (int k = 0; k < depth; ++k) {
        sum += a[static_cast<long>(r) * depth + k] *
               w[static_cast<long>(k) * n + j];
      }
      out[static_cast<long>(r) * n + j] += sum;
    }
  }
}

}  // namespace internal

// out[r, 0..n) += Σ_k a[r, k] · w[k, 0..n) for r < rows; a is rows x depth,
// w is depth x n and out rows x n, all row-major and contiguous. Rows go in
// blocks of eight and four (then the last one to three together), so that
// each loaded piece of w feeds several accumulators held in registers.
template <typename S>
void GemmAcc(int rows, int depth, int n, const S* a, const S* w, S* out) {
  int r = 0;
  for (; r + 8 <= rows; r += 8) {
    internal::GemmRows<S, 8>(depth, n, a + static_cast<long>(r) * depth, w,
                             out + static_cast<long>(r) * n);
  }
  for (; r + 4 <= rows; r += 4) {
    internal::GemmRows<S, 4>(depth, n, a + static_cast<long>(r) * depth, w,
                             out + static_cast<long>(r) * n);
  }
  const S* ar = a + static_cast<long>(r) * depth;
  S* orow = out + static_cast<long>(r) * n;
  switch (rows - r) {
    case 3:
      internal::GemmRows<S, 3>(depth, n, ar, w, orow);
      break;
    case 2:
      internal::GemmRows<S, 2>(depth, n, ar, w, orow);
      break;
    case 1:
      internal::GemmRows<S, 1>(depth, n, ar, w, orow);
      break;
    default:
      break;
  }
}

// One cell step for `rows` sequences. gates (rows x 4H) holds the
// pre-activations on entry and the activations i, f, g, o on return.
// c_prev (rows x H) may be null for the zero initial state. Writes the new
// cell state, tanh of it and the hidden state (rows x H each).
template <typename S>
void CellForward(int rows, int h, S* gates, const S* c_prev, S* cell,
                 S* tanh_cell, S* hidden) {
  for (int r = 0; r < rows; ++r) {
    S* gr = gates + static_cast<long>(r) * 4 * h;
    ArrayMap<S> ifg(gr, 2 * h);
    ifg = ifg.logistic();
    ArrayMap<S> g(gr + 2 * h, h);
    g = g.tanh();
    ArrayMap<S> o(gr + 3 * h, h);
    o = o.logistic();
    ConstArrayMap<S> i(gr, h), f(gr + h, h);
    ArrayMap<S> c(cell + static_cast<long>(r) * h, h);
    if (c_prev != nullptr) {
      c = f * ConstArrayMap<S>(c_prev + static_cast<long>(r) * h, h) + i * g;
    } else {
      c = i * g;
    }
    ArrayMap<S> tc(tanh_cell + static_cast<long>(r) * h, h);
    tc = c.tanh();
    ArrayMap<S>(hidden + static_cast<long>(r) * h, h) = o * tc;
  }
}

// The backward of CellForward for `rows` sequences. dh (rows x H) is the
// gradient of the loss wrt the step's hidden state; dc (rows x H) holds the
// gradient wrt the step's cell state coming from the next step on entry and
// the gradient wrt c_prev on return. Writes the gradient wrt the gate
// pre-activations to dgates (rows x 4H). c_prev may be null (zero state).
template <typename S>
void CellBackward(int rows, int h, const S* gates, const S* c_prev,
                  const S* tanh_cell, const S* dh, S* dc, S* dgates) {
  for (int r = 0; r < rows; ++r) {
    const S* gr = gates + static_cast<long>(r) * 4 * h;
    ConstArrayMap<S> i(gr, h), f(gr + h, h), g(gr + 2 * h, h), o(gr + 3 * h, h);
    ConstArrayMap<S> tc(tanh_cell + static_cast<long>(r) * h, h);
    ConstArrayMap<S> dhr(dh + static_cast<long>(r) * h, h);
    ArrayMap<S> dcr(dc + static_cast<long>(r) * h, h);
    S* dgr = dgates + static_cast<long>(r) * 4 * h;
    dcr += dhr * o * (S(1) - tc * tc);
    ArrayMap<S>(dgr, h) = dcr * g * i * (S(1) - i);
    if (c_prev != nullptr) {
      ConstArrayMap<S> cp(c_prev + static_cast<long>(r) * h, h);
      ArrayMap<S>(dgr + h, h) = dcr * cp * f * (S(1) - f);
    } else {
      ArrayMap<S>(dgr + h, h).setZero();
    }
    ArrayMap<S>(dgr + 2 * h, h) = dcr * i * (S(1) - g * g);
    ArrayMap<S>(dgr + 3 * h, h) = dhr * tc * o * (S(1) - o);
    dcr *= f;
  }
}

// Replaces each row of `values` (rows x n) by its softmax.
template <typename S>
void SoftmaxRows(int rows, int n, S* values) {
  for (int r = 0; r < rows; ++r) {
    S* v = values + static_cast<long>(r) * n;
    const S top = *std::max_element(v, v + n);
    S sum = 0;
    for (int j = 0; j < n; ++j) {
      v[j] = std::exp(v[j] - top);
      sum += v[j];
    }
    const S inv = S(1) / sum;
    for (int j = 0; j < n; ++j) v[j] *= inv;
  }
}

}  // namespace wentwrong::lstm
