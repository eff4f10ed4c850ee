// The linear-chain CRF: weight layout, state scores, forward-backward,
// Viterbi and forward filtering (Lafferty et al. 2001; the scaled recursions
// of Rabiner 1989, as CRFsuite computes them).
//
// With L labels and A attributes the model is
//   p(y | x) = exp(sum_t [state(x_t, y_t) + trans[y_{t-1}][y_t]]) / Z(x),
//   state(x_t, y) = sum over the active attributes a of x_t of w[a][y].
// The weights are one vector: state[a][y] at a * L + y (the L weights of an
// attribute are contiguous, so a step's scores are a sum of rows), then
// trans[i][j] at A * L + i * L + j.
//
// Forward-backward runs in exp space with per-step scaling (exact, and much
// cheaper than a log-sum-exp per cell): every step's scores are shifted by
// their maximum before exp and the shifts are added back into log Z, so
// nothing overflows. Viterbi runs in log space.
#pragma once

#include <cstddef>
#include <cstdint>
#include <type_traits>
#include <vector>

namespace wentwrong::crf {

struct CrfShape {
  int num_labels = 0;
  int num_attributes = 0;

  size_t state_size() const {
    return static_cast<size_t>(num_attributes) * num_labels;
  }
  size_t trans_offset() const { return state_size(); }
  size_t size() const {
    return state_size() + static_cast<size_t>(num_labels) * num_labels;
  }
};

// Scratch for one sequence, sized once for the longest; the functions below
// never allocate.
struct Workspace {
  // Makes room for sequences of up to max_length steps and num_labels.
  void Resize(int max_length, int num_labels);

  int capacity = 0;
  std::vector<double> score;      // T x L state scores (the caller fills)
  std::vector<double> exp_state;  // T x L exp(score - max of the row)
  std::vector<double> alpha;      // T x L scaled forward (Viterbi: delta)
  std::vector<double> beta;       // T x L scaled backward
  std::vector<double> scale;      // T scaling factors
  std::vector<double> row;        // L
  std::vector<int32_t> back;      // T x L Viterbi back pointers
};

// m[i * L + j] = exp(trans[i * L + j] - max over all i, j); returns the max.
double ExpTransitions(const double* trans, int num_labels, double* m);

// score[t * L + y] = sum over the active attributes a of step t of
// state[a * L + y], for T steps whose attributes are
// attrs[step_begin[t] .. step_begin[t + 1]).
void StateScores(const double* state, int num_labels, int T,
                 const int32_t* step_begin, const int32_t* attrs,
                 double* score);

// Scaled forward and backward recursions over ws.score (T x L, T >= 1)
// with exp_trans and trans_max from ExpTransitions. Fills ws.exp_state,
// ws.alpha, ws.beta and ws.scale; returns log Z(x).
double ForwardBackward(const double* exp_trans, double trans_max, int T,
                       int num_labels, Workspace& ws);

// After ForwardBackward: out[t * L + y] = P(y_t = y | x).
void Marginals(int T, int num_labels, const Workspace& ws, double* out);

// After ForwardBackward: adds the model's expectation of every feature to
// the gradient: grad_state[a * L + y] += P(y_t = y | x) for every active a
// of step t, grad_trans[i * L + j] += P(y_t = i, y_{t+1} = j | x). If
// decoded is not null, writes argmax_y P(y_t = y | x) to decoded[t].
// Uses ws.row as scratch.
void AccumulateExpectations(const double* exp_trans, int T, int num_labels,
                            const int32_t* step_begin, const int32_t* attrs,
                            Workspace& ws, double* grad_state,
                            double* grad_trans, int32_t* decoded);

// The most probable labelling of ws.score (T x L, T >= 1) under trans
// (log space). Writes it to labels[0..T) and returns its score; clobbers
// ws.alpha and ws.back.
double Viterbi(const double* trans, int T, int num_labels, Workspace& ws,
               int32_t* labels);

// One step of forward filtering in log space: next[j] = log P(y_t = j |
// x_0..t), from prev[i] = log P(y_{t-1} = i | x_0..t-1) (nullptr at t = 0)
// and the step's state scores. next must not alias prev.
void FilterStep(const double* trans, const double* score, int num_labels,
                const double* prev, double* next);

// Forward-backward in log space (log-sum-exp per cell): slower than
// ForwardBackward but immune to any weight magnitude. Writes
// out[t * L + y] = P(y_t = y | x) for score (T x L) and returns log Z(x).
// `scratch` needs 2 * T * L doubles.
double LogSpaceMarginals(const double* trans, const double* score, int T,
                         int num_labels, double* scratch, double* out);

// The unnormalised log score of labelling y (T labels) of ws.score.
double PathScore(const double* trans, int T, int num_labels,
                 const double* score, const int32_t* y);

// Calls f(std::integral_constant<int, L>) for the label counts that have
// specialised kernels and f(std::integral_constant<int, 0>) (runtime L)
// otherwise.
template <typename F>
decltype(auto) DispatchLabels(int num_labels, F&& f) {
  switch (num_labels) {
    case 2:
      return f(std::integral_constant<int, 2>());
    case 3:
      return f(std::integral_constant<int, 3>());
    case 4:
      return f(std::integral_constant<int, 4>());
    case 5:
      return f(std::integral_constant<int, 5>());
    case 6:
      return f(std::integral_constant<int, 6>());
    case 8:
      return f(std::integral_constant<int, 8>());
    default:
      return f(std::integral_constant<int, 0>());
  }
}

}  // namespace wentwrong::crf
