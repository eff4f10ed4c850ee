#include "engine/identify/crf/crf_objective.h"

#include <algorithm>
#include <exception>
#include <thread>

namespace wentwrong::crf {
namespace {

// Empirical counts: every (active attribute, gold label) of every step and
// every gold transition.
std::vector<double> ObservedCounts(const AttributeSequences& data,
                                   const CrfShape& shape) {
  std::vector<double> counts(shape.size(), 0.0);
  const int L = shape.num_labels;
  double* trans = counts.data() + shape.trans_offset();
  for (int s = 0; s < data.num_sequences(); ++s) {
    for (int t = data.seq_begin[s]; t < data.seq_begin[s + 1]; ++t) {
      const int y = data.labels[t];
      for (int32_t k = data.step_begin[t]; k < data.step_begin[t + 1]; ++k) {
        counts[static_cast<size_t>(data.attrs[k]) * L + y] += 1.0;
      }
      if (t > data.seq_begin[s]) trans[data.labels[t - 1] * L + y] += 1.0;
    }
  }
  return counts;
}

}  // namespace

CrfObjective::CrfObjective(const AttributeSequences& data,
                           const ObjectiveOptions& options)
    : data_(data),
      options_(options),
      shape_{data.num_labels, data.num_attributes},
      observed_(ObservedCounts(data, shape_)),
      exp_trans_(static_cast<size_t>(shape_.num_labels) * shape_.num_labels),
      confusion_(static_cast<size_t>(shape_.num_labels) * shape_.num_labels) {
  const int threads = std::max(1, options.threads);
  const int64_t steps = data.num_steps();
  int seq = 0;
  for (int b = 0; b < threads; ++b) {
    Block block;
    block.seq_begin = seq;
    // Contiguous blocks ending where the cumulative step count passes the
    // b+1-th share.
    const int64_t target = steps * (b + 1) / threads;
    while (seq < data.num_sequences() &&
           (b + 1 == threads || data.seq_begin[seq + 1] <= target)) {
      ++seq;
    }
    block.seq_end = seq;
    block.ws.Resize(std::max(1, data.max_length), shape_.num_labels);
    block.grad.assign(shape_.size(), 0.0);
    block.decoded.assign(std::max(1, data.max_length), 0);
    block.confusion.assign(confusion_.size(), 0);
    blocks_.push_back(std::move(block));
  }
}

void CrfObjective::RunBlock(Block& block, const double* w) {
  const int L = shape_.num_labels;
  std::fill(block.grad.begin(), block.grad.end(), 0.0);
  std::fill(block.confusion.begin(), block.confusion.end(), 0);
  block.log_z = 0.0;
  double* grad_trans = block.grad.data() + shape_.trans_offset();
  for (int s = block.seq_begin; s < block.seq_end; ++s) {
    const int first = data_.seq_begin[s];
    const int T = data_.seq_begin[s + 1] - first;
    const int32_t* step_begin = data_.step_begin.data() + first;
    StateScores(w, L, T, step_begin, data_.attrs.data(), block.ws.score.data());
    block.log_z +=
        ForwardBackward(exp_trans_.data(), trans_max_, T, L, block.ws);
    AccumulateExpectations(exp_trans_.data(), T, L, step_begin,
                           data_.attrs.data(), block.ws, block.grad.data(),
                           grad_trans, block.decoded.data());
    for (int t = 0; t < T; ++t) {
      ++block.confusion[data_.labels[first + t] * L + block.decoded[t]];
    }
  }
}

double CrfObjective::Evaluate(const double* w, double* grad) {
  const int L = shape_.num_labels;
  trans_max_ = ExpTransitions(w + shape_.trans_offset(), L, exp_trans_.data());
  if (blocks_.size() == 1) {
    RunBlock(blocks_[0], w);
  } else {
    std::vector<std::thread> workers;
    size_t b = 1;
    // A thread that cannot start leaves its block (and the rest) to this
    // one: no exception escapes into liblbfgs.
    try {
      workers.reserve(blocks_.size() - 1);
      for (; b < blocks_.size(); ++b) {
        workers.emplace_back([this, b, w] { RunBlock(blocks_[b], w); });
      }
    } catch (const std::exception&) {
    }
    for (size_t rest = b; rest < blocks_.size(); ++rest) {
      RunBlock(blocks_[rest], w);
    }
    RunBlock(blocks_[0], w);
    for (std::thread& worker : workers) worker.join();
  }
  const size_t n = shape_.size();
  const double c2 = options_.c2;
  double log_z = 0.0;
  for (const Block& block : blocks_) log_z += block.log_z;
  double gold = 0.0;
  double norm2 = 0.0;
  for (size_t k = 0; k < n; ++k) {
    double g = blocks_[0].grad[k];
    for (size_t b = 1; b < blocks_.size(); ++b) g += blocks_[b].grad[k];
    grad[k] = g - observed_[k] + 2.0 * c2 * w[k];
    gold += w[k] * observed_[k];
    norm2 += w[k] * w[k];
  }
  std::fill(confusion_.begin(), confusion_.end(), 0);
  for (const Block& block : blocks_) {
    for (size_t k = 0; k < confusion_.size(); ++k) {
      confusion_[k] += block.confusion[k];
    }
  }
  last_nll_ = log_z - gold;
  return last_nll_ + c2 * norm2;
}

}  // namespace wentwrong::crf
