// Step and case metrics: confusion matrices, per-class precision, recall and
// F-score, and mean and standard deviation over splits.
#pragma once

#include <cstdint>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "engine/core/types.h"

namespace wentwrong::eval {

// Counts of (gold, predicted) pairs over num_classes classes: row = gold,
// column = predicted.
class ConfusionMatrix {
 public:
  explicit ConfusionMatrix(int num_classes = 0);

  int size() const { return n_; }
  int64_t at(int gold, int predicted) const {
    return counts_[static_cast<size_t>(gold) * n_ + predicted];
  }
  int64_t RowTotal(int gold) const;
  int64_t ColumnTotal(int predicted) const;
  int64_t Total() const;
  // Sum of the diagonal.
  int64_t Correct() const;

  // Adds `count` to (gold, predicted). InvalidArgument if either is outside
  // [0, size()) or count is negative; the matrix is then unchanged.
  [[nodiscard]] absl::Status Add(int gold, int predicted, int64_t count = 1);
  // Adds every step: gold[t] against predicted[t]. InvalidArgument (and
  // nothing added) if the lengths differ or a label is out of range.
  [[nodiscard]] absl::Status AddLabels(const Labels& gold,
                                       const Labels& predicted);
  // Adds `other` cell by cell. InvalidArgument if the sizes differ.
  [[nodiscard]] absl::Status Merge(const ConfusionMatrix& other);

  // Each row divided by its total; a row without counts stays all zero.
  std::vector<std::vector<double>> RowNormalised() const;
  std::vector<std::vector<int64_t>> Rows() const;

 private:
  int n_;
  std::vector<int64_t> counts_;
};

// One class's scores on one split. With tp, fp, fn its counts:
// precision = tp / (tp + fp), recall = tp / (tp + fn), f1 = 2pr / (p + r);
// a zero denominator gives 0 (a class never predicted has precision 0, a
// class predicted but absent has recall 0). `present` is false when the
// class is neither gold nor predicted anywhere (tp + fp + fn == 0): its
// scores are then undefined and the split does not count for that class.
struct ClassScores {
  double precision = 0;
  double recall = 0;
  double f1 = 0;
  int64_t support = 0;  // gold count, tp + fn
  bool present = false;
};

// Scores of every class of `m`.
std::vector<ClassScores> ScoreClasses(const ConfusionMatrix& m);

// Mean and sample standard deviation (divisor n - 1; 0 when n < 2) of n
// values.
struct MeanStd {
  double mean = 0;
  double std = 0;
  int n = 0;
};
MeanStd Summarise(const std::vector<double>& values);

// Mean and median of `values` (0 and 0 when empty).
std::pair<double, double> MeanMedian(std::vector<double> values);

}  // namespace wentwrong::eval
