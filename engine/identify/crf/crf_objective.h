// The CRF's training objective: the L2-regularised negative log-likelihood
// of the gold labellings and its gradient,
//   f(w) = sum_s [log Z(x_s) - w . phi(x_s, y_s)] + c2 ||w||^2,
//   grad f = sum_s [E_{p(y | x_s)} phi(x_s, y) - phi(x_s, y_s)] + 2 c2 w
// (the regulariser as CRFsuite's train_lbfgs defines it).
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "engine/identify/crf/crf_features.h"
#include "engine/identify/crf/crf_model.h"
#include "engine/identify/train_scores.h"

namespace wentwrong::crf {

struct ObjectiveOptions {
  // Coefficient of the L2 term c2 ||w||^2 (>= 0). Default 1, CRFsuite's.
  double c2 = 1.0;
  // Threads (>= 1). The sequences are cut into this many contiguous blocks
  // of about equal steps, each with its own gradient buffer, summed in block
  // order: a given thread count always gives the same result. Default 1.
  int threads = 1;
};

class CrfObjective {
 public:
  // `data` must outlive the objective. Precomputes the empirical feature
  // counts and sizes every buffer; Evaluate then allocates nothing (beyond
  // starting threads when options.threads > 1).
  CrfObjective(const AttributeSequences& data, const ObjectiveOptions& options);
  CrfObjective(const CrfObjective&) = delete;
  CrfObjective& operator=(const CrfObjective&) = delete;

  const CrfShape& shape() const { return shape_; }
  size_t dimension() const { return shape_.size(); }

  // Returns f(w) and writes grad f(w) to grad (dimension() doubles each;
  // grad must not alias w).
  double Evaluate(const double* w, double* grad);

  // Of the last Evaluate: the negative log-likelihood without the L2 term,
  // and confusion[gold * L + decoded] over every training step decoded by
  // its largest marginal.
  double last_nll() const { return last_nll_; }
  const std::vector<int64_t>& confusion() const { return confusion_; }

 private:
  struct Block {
    int seq_begin = 0;
    int seq_end = 0;
    Workspace ws;
    std::vector<double> grad;
    std::vector<int32_t> decoded;
    std::vector<int64_t> confusion;
    double log_z = 0;
  };
  void RunBlock(Block& block, const double* w);

  const AttributeSequences& data_;
  const ObjectiveOptions options_;
  const CrfShape shape_;
  std::vector<double> observed_;  // sum_s phi(x_s, y_s)
  std::vector<double> exp_trans_;
  double trans_max_ = 0;
  std::vector<Block> blocks_;
  std::vector<int64_t> confusion_;
  double last_nll_ = 0;
};

// MacroF1 of the confusion matrix lives in engine/identify/train_scores.h.
using ::wentwrong::MacroF1;

}  // namespace wentwrong::crf
