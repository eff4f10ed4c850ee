// Forward pass and backpropagation through time of the LSTM classifier over
// a slice of sequences stepped in lockstep.
//
// The slice is packed like PyTorch's PackedSequence: sequences sorted by
// decreasing length, step-major, so that step t occupies rows
// offset[t] .. offset[t] + active[t] and the sequences still running at t are
// a prefix. The input projection of every step and every weight gradient is
// then one large matrix product; only the recurrent products H x 4H remain
// inside the time loop. No allocation happens once the workspace has grown to
// the largest slice.
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <vector>

#include "engine/identify/lstm/lstm_kernels.h"
#include "engine/identify/lstm/lstm_params.h"

namespace wentwrong::lstm {

// Row layout of a packed slice.
struct PackedLayout {
  std::vector<int> offset;  // steps() + 1 entries; offset[t] = first row of t
  std::vector<int> active;  // sequences running at step t (non-increasing)
  int steps() const { return static_cast<int>(active.size()); }
  int rows() const { return offset.empty() ? 0 : offset.back(); }
};

// The layout of sequences with `lengths` (sorted decreasing, each >= 1).
inline void BuildLayout(const std::vector<int>& lengths, PackedLayout* out) {
  const int steps = lengths.empty() ? 0 : lengths.front();
  out->active.assign(steps, 0);
  out->offset.assign(steps + 1, 0);
  for (int t = 0; t < steps; ++t) {
    int n = 0;
    while (n < static_cast<int>(lengths.size()) && lengths[n] > t) ++n;
    out->active[t] = n;
    out->offset[t + 1] = out->offset[t] + n;
  }
}

// Buffers of one slice, reused across slices; Resize only grows them. A
// forward-only workspace (Label) holds no buffers for backpropagation.
template <typename S>
struct Workspace {
  LstmShape shape;
  bool backward = true;          // whether Backward may run on it
  AlignedVector<S> x;            // rows x I, packed input (filled by caller)
  AlignedVector<S> gates;        // rows x 4H activations
  AlignedVector<S> cell;         // rows x H
  AlignedVector<S> tanh_cell;    // rows x H
  AlignedVector<S> hidden;       // rows x H
  AlignedVector<S> hidden_prev;  // rows x H: h_{t-1} of each row (0 at t=0)
  AlignedVector<S> probs;        // rows x C softmax outputs
  AlignedVector<S> dlogits;      // rows x C
  AlignedVector<S> dhidden;      // rows x H from the output layer
  AlignedVector<S> dgates;       // rows x 4H
  AlignedVector<S> dh_next;      // lanes x H recurrent gradient
  AlignedVector<S> dc_next;      // lanes x H
  AlignedVector<S> dh;           // lanes x H
  AlignedVector<S> colsum;       // 4H

  void Resize(const LstmShape& s, int rows, int lanes, bool for_backward) {
    shape = s;
    backward = for_backward;
    auto grow = [](AlignedVector<S>& v, long n) {
      if (static_cast<long>(v.size()) < n) v.resize(n);
    };
    const long h = s.hidden;
    grow(x, rows * static_cast<long>(s.input));
    grow(gates, rows * 4 * h);
    grow(cell, rows * h);
    grow(tanh_cell, rows * h);
    grow(hidden, rows * h);
    grow(probs, rows * static_cast<long>(s.classes));
    if (!backward) return;
    grow(hidden_prev, rows * h);
    grow(dlogits, rows * static_cast<long>(s.classes));
    grow(dhidden, rows * h);
    grow(dgates, rows * 4 * h);
    grow(dh_next, lanes * h);
    grow(dc_next, lanes * h);
    grow(dh, lanes * h);
    grow(colsum, 4 * h);
  }
};

// Forward pass over the packed slice in ws->x. w_hh_t is weight_hh
// transposed (H x 4H row-major), so that the recurrent product streams
// contiguous rows. Fills gates, cell, tanh_cell, hidden, probs and, if
// ws->backward, hidden_prev.
template <typename S>
void Forward(const LstmParams<S>& p, const S* w_hh_t, const PackedLayout& lay,
             Workspace<S>* ws) {
  const LstmShape& s = p.shape();
  const int h = s.hidden, g4 = 4 * s.hidden, rows = lay.rows();
  MapMatrix<S> gates(ws->gates.data(), rows, g4);
  gates.noalias() = ConstMapMatrix<S>(ws->x.data(), rows, s.input) *
                    p.weight_ih().transpose();
  gates.rowwise() += (p.bias_ih() + p.bias_hh()).transpose();
  if (ws->backward) {
    std::fill_n(ws->hidden_prev.data(), static_cast<long>(rows) * h, S(0));
  }
  for (int t = 0; t < lay.steps(); ++t) {
    const int n = lay.active[t];
    const long r0 = lay.offset[t];
    S* gt = ws->gates.data() + r0 * g4;
    const S* c_prev = nullptr;
    if (t > 0) {
      const long rp = lay.offset[t - 1];
      GemmAcc(n, h, g4, ws->hidden.data() + rp * h, w_hh_t, gt);
      c_prev = ws->cell.data() + rp * h;
    }
    CellForward(n, h, gt, c_prev, ws->cell.data() + r0 * h,
                ws->tanh_cell.data() + r0 * h, ws->hidden.data() + r0 * h);
    if (ws->backward && t + 1 < lay.steps()) {
      std::copy_n(ws->hidden.data() + r0 * h,
                  static_cast<long>(lay.active[t + 1]) * h,
                  ws->hidden_prev.data() + lay.offset[t + 1] * h);
    }
  }
  MapMatrix<S> probs(ws->probs.data(), rows, s.classes);
  probs.noalias() = ConstMapMatrix<S>(ws->hidden.data(), rows, h) *
                    p.out_weight().transpose();
  probs.rowwise() += p.out_bias().transpose();
  SoftmaxRows(rows, s.classes, ws->probs.data());
}

// Backpropagation through time after Forward (ws->backward must be set).
// row_weight[r] is the factor of row r's cross-entropy -log probs[r, labels[r]]
// in the loss (e.g. 1 / steps of the minibatch). Adds the gradient of the loss
// to *grad (same shape as p) and returns Σ_r row_weight[r] · (-log p).
template <typename S>
double Backward(const LstmParams<S>& p, const PackedLayout& lay,
                const int* labels, const S* row_weight, Workspace<S>* ws,
                LstmParams<S>* grad) {
  const LstmShape& s = p.shape();
  const int h = s.hidden, g4 = 4 * s.hidden, rows = lay.rows(), c = s.classes;
  double loss = 0;
  for (int r = 0; r < rows; ++r) {
    const S* pr = ws->probs.data() + static_cast<long>(r) * c;
    S* dr = ws->dlogits.data() + static_cast<long>(r) * c;
    loss -= row_weight[r] * std::log(std::max<double>(pr[labels[r]], 1e-30));
    for (int j = 0; j < c; ++j) dr[j] = row_weight[r] * pr[j];
    dr[labels[r]] -= row_weight[r];
  }
  ConstMapMatrix<S> dlogits(ws->dlogits.data(), rows, c);
  ConstMapMatrix<S> hidden(ws->hidden.data(), rows, h);
  grad->out_weight().noalias() += dlogits.transpose() * hidden;
  grad->out_bias() += dlogits.colwise().sum().transpose();
  MapMatrix<S>(ws->dhidden.data(), rows, h).noalias() =
      dlogits * p.out_weight();

  const int lanes = lay.steps() > 0 ? lay.active[0] : 0;
  std::fill_n(ws->dh_next.data(), static_cast<long>(lanes) * h, S(0));
  std::fill_n(ws->dc_next.data(), static_cast<long>(lanes) * h, S(0));
  const S* w_hh = p.weight_hh().data();  // 4H x H: rows are gate units
  for (int t = lay.steps() - 1; t >= 0; --t) {
    const int n = lay.active[t];
    const long r0 = lay.offset[t];
    ArrayMap<S>(ws->dh.data(), static_cast<long>(n) * h) =
        ConstArrayMap<S>(ws->dhidden.data() + r0 * h,
                         static_cast<long>(n) * h) +
        ConstArrayMap<S>(ws->dh_next.data(), static_cast<long>(n) * h);
    const S* c_prev =
        t > 0 ? ws->cell.data() + static_cast<long>(lay.offset[t - 1]) * h
              : nullptr;
    S* dgt = ws->dgates.data() + r0 * g4;
    CellBackward(n, h, ws->gates.data() + r0 * g4, c_prev,
                 ws->tanh_cell.data() + r0 * h, ws->dh.data(),
                 ws->dc_next.data(), dgt);
    if (t > 0) {
      std::fill_n(ws->dh_next.data(), static_cast<long>(n) * h, S(0));
      GemmAcc(n, g4, h, dgt, w_hh, ws->dh_next.data());
    }
  }
  ConstMapMatrix<S> dgates(ws->dgates.data(), rows, g4);
  grad->weight_ih().noalias() +=
      dgates.transpose() * ConstMapMatrix<S>(ws->x.data(), rows, s.input);
  grad->weight_hh().noalias() +=
      dgates.transpose() * ConstMapMatrix<S>(ws->hidden_prev.data(), rows, h);
  MapVector<S> bias(ws->colsum.data(), g4);
  bias.noalias() = dgates.colwise().sum().transpose();
  grad->bias_ih() += bias;
  grad->bias_hh() += bias;
  return loss;
}

}  // namespace wentwrong::lstm
