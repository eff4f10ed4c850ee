#include "engine/identify/crf/crf_model.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

namespace wentwrong::crf {
namespace {

// Every kernel is a template over the label count: kL > 0 fixes it at
// compile time (the compiler then unrolls and vectorises the label loops),
// kL == 0 takes the runtime value.
template <int kL>
constexpr int Labels(int runtime) {
  return kL > 0 ? kL : runtime;
}

template <int kL>
void StateScoresT(const double* __restrict state, int l_runtime, int T,
                  const int32_t* __restrict step_begin,
                  const int32_t* __restrict attrs, double* __restrict score) {
  const int L = Labels<kL>(l_runtime);
  for (int t = 0; t < T; ++t) {
    double* __restrict s = score + static_cast<size_t>(t) * L;
    for (int y = 0; y < L; ++y) s[y] = 0.0;
    for (int32_t k = step_begin[t]; k < step_begin[t + 1]; ++k) {
      const double* __restrict w = state + static_cast<size_t>(attrs[k]) * L;
      for (int y = 0; y < L; ++y) s[y] += w[y];
    }
  }
}

// exp_state[t] = exp(score[t] - max); returns the sum of the maxima.
template <int kL>
double ExpStates(int l_runtime, int T, const double* __restrict score,
                 double* __restrict exp_state) {
  const int L = Labels<kL>(l_runtime);
  double shift = 0.0;
  for (int t = 0; t < T; ++t) {
    const double* s = score + static_cast<size_t>(t) * L;
    double* e = exp_state + static_cast<size_t>(t) * L;
    double m = s[0];
    for (int y = 1; y < L; ++y) m = std::max(m, s[y]);
    for (int y = 0; y < L; ++y) e[y] = std::exp(s[y] - m);
    shift += m;
  }
  return shift;
}

// Scaled forward recursion over ws.exp_state; returns sum_t log scale[t].
template <int kL>
double ForwardT(const double* __restrict m, int l_runtime, int T,
                Workspace& ws) {
  const int L = Labels<kL>(l_runtime);
  const double* __restrict e = ws.exp_state.data();
  double* __restrict alpha = ws.alpha.data();
  double* __restrict scale = ws.scale.data();
  double sum = 0.0;
  for (int y = 0; y < L; ++y) sum += alpha[y] = e[y];
  scale[0] = 1.0 / sum;
  for (int y = 0; y < L; ++y) alpha[y] *= scale[0];
  // sum_t log scale[t], with one log per run of factors whose product stays
  // within [1e-200, 1e200] instead of one per step.
  double log_scale = 0.0;
  double product = scale[0];
  for (int t = 1; t < T; ++t) {
    const double* __restrict prev = alpha + static_cast<size_t>(t - 1) * L;
    double* __restrict cur = alpha + static_cast<size_t>(t) * L;
    const double* __restrict et = e + static_cast<size_t>(t) * L;
    for (int j = 0; j < L; ++j) cur[j] = 0.0;
    for (int i = 0; i < L; ++i) {
      const double a = prev[i];
      for (int j = 0; j < L; ++j) cur[j] += a * m[i * L + j];
    }
    sum = 0.0;
    for (int j = 0; j < L; ++j) sum += cur[j] *= et[j];
    scale[t] = 1.0 / sum;
    for (int j = 0; j < L; ++j) cur[j] *= scale[t];
    if (scale[t] < 1e-100 || scale[t] > 1e100) {
      log_scale += std::log(scale[t]);  // extreme weights: no overflow
      continue;
    }
    product *= scale[t];
    if (product < 1e-200 || product > 1e200) {
      log_scale += std::log(product);
      product = 1.0;
    }
  }
  return log_scale + std::log(product);
}

// Scaled backward recursion with the forward pass's scaling factors.
template <int kL>
void BackwardT(const double* __restrict m, int l_runtime, int T,
               Workspace& ws) {
  const int L = Labels<kL>(l_runtime);
  const double* __restrict e = ws.exp_state.data();
  const double* __restrict scale = ws.scale.data();
  double* __restrict beta = ws.beta.data();
  double* __restrict last = beta + static_cast<size_t>(T - 1) * L;
  for (int y = 0; y < L; ++y) last[y] = scale[T - 1];
  double* __restrict tmp = ws.row.data();
  for (int t = T - 2; t >= 0; --t) {
    const double* __restrict next = beta + static_cast<size_t>(t + 1) * L;
    const double* __restrict en = e + static_cast<size_t>(t + 1) * L;
    double* __restrict cur = beta + static_cast<size_t>(t) * L;
    for (int j = 0; j < L; ++j) tmp[j] = en[j] * next[j];
    for (int i = 0; i < L; ++i) {
      double b = 0.0;
      for (int j = 0; j < L; ++j) b += m[i * L + j] * tmp[j];
      cur[i] = b * scale[t];
    }
  }
}

// log Z = the shifts taken out of the state scores and the transitions,
// minus the log scaling factors.
template <int kL>
double ForwardBackwardT(const double* m, double trans_max, int l_runtime, int T,
                        Workspace& ws) {
  const double shift =
      ExpStates<kL>(l_runtime, T, ws.score.data(), ws.exp_state.data());
  const double log_scale = ForwardT<kL>(m, l_runtime, T, ws);
  BackwardT<kL>(m, l_runtime, T, ws);
  return shift + (T - 1) * trans_max - log_scale;
}

// GCC vector types of 2, 4 and 8 doubles (declared outside templates: a
// vector_size that depends on a template parameter is not applied).
typedef double Row2 __attribute__((vector_size(2 * sizeof(double))));
typedef double Row4 __attribute__((vector_size(4 * sizeof(double))));
typedef double Row8 __attribute__((vector_size(8 * sizeof(double))));
template <int kL>
struct RowVector;
template <>
struct RowVector<2> {
  using type = Row2;
};
template <>
struct RowVector<4> {
  using type = Row4;
};
template <>
struct RowVector<8> {
  using type = Row8;
};

// grad[a * L + y] += p[y] for every attribute a in [begin, end). For 2, 4
// or 8 labels a row is one vector: the compiler does not vectorise the
// read-modify-write of a short row by itself.
template <int kL>
void AddToRows(const double* p, int l_runtime, const int32_t* begin,
               const int32_t* end, double* grad) {
  if constexpr (kL == 2 || kL == 4 || kL == 8) {
    using Row = typename RowVector<kL>::type;
    static_assert(sizeof(Row) == kL * sizeof(double));
    Row pv;
    std::memcpy(&pv, p, sizeof(Row));
    for (const int32_t* k = begin; k != end; ++k) {
      double* g = grad + static_cast<size_t>(*k) * kL;
      Row gv;
      std::memcpy(&gv, g, sizeof(Row));
      gv += pv;
      std::memcpy(g, &gv, sizeof(Row));
    }
  } else {
    const int L = Labels<kL>(l_runtime);
    for (const int32_t* k = begin; k != end; ++k) {
      double* __restrict g = grad + static_cast<size_t>(*k) * L;
      for (int y = 0; y < L; ++y) g[y] += p[y];
    }
  }
}

template <int kL>
void AccumulateT(const double* __restrict m, int l_runtime, int T,
                 const int32_t* __restrict step_begin,
                 const int32_t* __restrict attrs, Workspace& ws,
                 double* __restrict grad_state, double* __restrict grad_trans,
                 int32_t* decoded) {
  const int L = Labels<kL>(l_runtime);
  const double* __restrict alpha = ws.alpha.data();
  const double* __restrict beta = ws.beta.data();
  const double* __restrict e = ws.exp_state.data();
  constexpr int kStack = kL > 0 ? kL : 1;
  double stack_row[kStack];
  double* __restrict p = kL > 0 ? stack_row : ws.row.data();
  for (int t = 0; t < T; ++t) {
    const double* a = alpha + static_cast<size_t>(t) * L;
    const double* b = beta + static_cast<size_t>(t) * L;
    const double inv = 1.0 / ws.scale[t];
    for (int y = 0; y < L; ++y) p[y] = a[y] * b[y] * inv;
    AddToRows<kL>(p, L, attrs + step_begin[t], attrs + step_begin[t + 1],
                  grad_state);
    if (decoded != nullptr) {
      decoded[t] = static_cast<int32_t>(std::max_element(p, p + L) - p);
    }
    if (t + 1 == T) break;
    const double* bn = beta + static_cast<size_t>(t + 1) * L;
    const double* en = e + static_cast<size_t>(t + 1) * L;
    for (int j = 0; j < L; ++j) p[j] = en[j] * bn[j];
    for (int i = 0; i < L; ++i) {
      for (int j = 0; j < L; ++j)
        grad_trans[i * L + j] += a[i] * m[i * L + j] * p[j];
    }
  }
}

template <int kL>
double ViterbiT(const double* __restrict trans, int l_runtime, int T,
                Workspace& ws, int32_t* labels) {
  const int L = Labels<kL>(l_runtime);
  const double* score = ws.score.data();
  double* delta = ws.alpha.data();
  int32_t* back = ws.back.data();
  for (int y = 0; y < L; ++y) delta[y] = score[y];
  for (int t = 1; t < T; ++t) {
    const double* prev = delta + static_cast<size_t>(t - 1) * L;
    double* cur = delta + static_cast<size_t>(t) * L;
    int32_t* bp = back + static_cast<size_t>(t) * L;
    for (int j = 0; j < L; ++j) {
      double best = prev[0] + trans[j];
      int32_t arg = 0;
      for (int i = 1; i < L; ++i) {
        const double v = prev[i] + trans[i * L + j];
        if (v > best) best = v, arg = i;
      }
      cur[j] = best + score[static_cast<size_t>(t) * L + j];
      bp[j] = arg;
    }
  }
  const double* last = delta + static_cast<size_t>(T - 1) * L;
  int32_t y = static_cast<int32_t>(std::max_element(last, last + L) - last);
  const double best = last[y];
  for (int t = T - 1; t >= 0; --t) {
    labels[t] = y;
    if (t > 0) y = back[static_cast<size_t>(t) * L + y];
  }
  return best;
}

}  // namespace

void Workspace::Resize(int max_length, int num_labels) {
  const size_t cells = static_cast<size_t>(max_length) * num_labels;
  if (score.size() < cells) {
    score.resize(cells);
    exp_state.resize(cells);
    alpha.resize(cells);
    beta.resize(cells);
    back.resize(cells);
  }
  if (scale.size() < static_cast<size_t>(max_length)) scale.resize(max_length);
  if (row.size() < static_cast<size_t>(num_labels)) row.resize(num_labels);
  capacity = std::max(capacity, max_length);
}

double ExpTransitions(const double* trans, int num_labels, double* m) {
  const int n = num_labels * num_labels;
  const double top = *std::max_element(trans, trans + n);
  for (int k = 0; k < n; ++k) m[k] = std::exp(trans[k] - top);
  return top;
}

void StateScores(const double* state, int num_labels, int T,
                 const int32_t* step_begin, const int32_t* attrs,
                 double* score) {
  DispatchLabels(num_labels, [&](auto k) {
    StateScoresT<decltype(k)::value>(state, num_labels, T, step_begin, attrs,
                                     score);
  });
}

double ForwardBackward(const double* exp_trans, double trans_max, int T,
                       int num_labels, Workspace& ws) {
  return DispatchLabels(num_labels, [&](auto k) {
    return ForwardBackwardT<decltype(k)::value>(exp_trans, trans_max,
                                                num_labels, T, ws);
  });
}

void Marginals(int T, int num_labels, const Workspace& ws, double* out) {
  for (int t = 0; t < T; ++t) {
    const double inv = 1.0 / ws.scale[t];
    for (int y = 0; y < num_labels; ++y) {
      const size_t c = static_cast<size_t>(t) * num_labels + y;
      out[c] = ws.alpha[c] * ws.beta[c] * inv;
    }
  }
}

void AccumulateExpectations(const double* exp_trans, int T, int num_labels,
                            const int32_t* step_begin, const int32_t* attrs,
                            Workspace& ws, double* grad_state,
                            double* grad_trans, int32_t* decoded) {
  DispatchLabels(num_labels, [&](auto k) {
    AccumulateT<decltype(k)::value>(exp_trans, num_labels, T, step_begin, attrs,
                                    ws, grad_state, grad_trans, decoded);
  });
}

double Viterbi(const double* trans, int T, int num_labels, Workspace& ws,
               int32_t* labels) {
  return DispatchLabels(num_labels, [&](auto k) {
    return ViterbiT<decltype(k)::value>(trans, num_labels, T, ws, labels);
  });
}

namespace {

// log sum_k exp(v[k * stride]) over n values.
double LogSumExp(const double* v, int n, int stride) {
  double top = v[0];
  for (int k = 1; k < n; ++k) top = std::max(top, v[k * stride]);
  if (std::isinf(top)) return top;
  double sum = 0.0;
  for (int k = 0; k < n; ++k) sum += std::exp(v[k * stride] - top);
  return top + std::log(sum);
}

}  // namespace

void FilterStep(const double* trans, const double* score, int num_labels,
                const double* prev, double* next) {
  const int L = num_labels;
  constexpr int kMaxStack = 64;
  double stack[kMaxStack];
  std::vector<double> heap(L > kMaxStack ? L : 0);
  double* terms = L > kMaxStack ? heap.data() : stack;
  for (int j = 0; j < L; ++j) {
    double a = 0.0;
    if (prev != nullptr) {
      for (int i = 0; i < L; ++i) terms[i] = prev[i] + trans[i * L + j];
      a = LogSumExp(terms, L, 1);
    }
    next[j] = a + score[j];
  }
  const double norm = LogSumExp(next, L, 1);
  for (int j = 0; j < L; ++j) next[j] -= norm;
}

double LogSpaceMarginals(const double* trans, const double* score, int T,
                         int num_labels, double* scratch, double* out) {
  const int L = num_labels;
  const auto cell = [L](int t, int y) {
    return static_cast<size_t>(t) * L + y;
  };
  double* la = scratch;                               // log alpha, T x L
  double* lb = scratch + static_cast<size_t>(T) * L;  // log beta, T x L
  std::vector<double> terms(L);
  for (int y = 0; y < L; ++y) la[y] = score[y];
  for (int t = 1; t < T; ++t) {
    for (int j = 0; j < L; ++j) {
      for (int i = 0; i < L; ++i)
        terms[i] = la[cell(t - 1, i)] + trans[i * L + j];
      la[cell(t, j)] = score[cell(t, j)] + LogSumExp(terms.data(), L, 1);
    }
  }
  for (int y = 0; y < L; ++y) lb[cell(T - 1, y)] = 0.0;
  for (int t = T - 2; t >= 0; --t) {
    for (int i = 0; i < L; ++i) {
      for (int j = 0; j < L; ++j) {
        terms[j] =
            trans[i * L + j] + score[cell(t + 1, j)] + lb[cell(t + 1, j)];
      }
      lb[cell(t, i)] = LogSumExp(terms.data(), L, 1);
    }
  }
  const double log_z = LogSumExp(la + cell(T - 1, 0), L, 1);
  for (int t = 0; t < T; ++t) {
    for (int y = 0; y < L; ++y) {
      out[cell(t, y)] = std::exp(la[cell(t, y)] + lb[cell(t, y)] - log_z);
    }
  }
  return log_z;
}

double PathScore(const double* trans, int T, int num_labels,
                 const double* score, const int32_t* y) {
  double s = 0.0;
  for (int t = 0; t < T; ++t) {
    s += score[static_cast<size_t>(t) * num_labels + y[t]];
    if (t > 0) s += trans[y[t - 1] * num_labels + y[t]];
  }
  return s;
}

}  // namespace wentwrong::crf
