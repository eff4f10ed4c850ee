#include "engine/eval/metrics.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"

namespace wentwrong::eval {

ConfusionMatrix::ConfusionMatrix(int num_classes)
    : n_(num_classes < 0 ? 0 : num_classes),
      counts_(static_cast<size_t>(n_) * n_, 0) {}

int64_t ConfusionMatrix::RowTotal(int gold) const {
  int64_t total = 0;
  for (int p = 0; p < n_; ++p) total += at(gold, p);
  return total;
}

int64_t ConfusionMatrix::ColumnTotal(int predicted) const {
  int64_t total = 0;
  for (int g = 0; g < n_; ++g) total += at(g, predicted);
  return total;
}

int64_t ConfusionMatrix::Total() const {
  int64_t total = 0;
  for (int64_t c : counts_) total += c;
  return total;
}

int64_t ConfusionMatrix::Correct() const {
  int64_t total = 0;
  for (int i = 0; i < n_; ++i) total += at(i, i);
  return total;
}

absl::Status ConfusionMatrix::Add(int gold, int predicted, int64_t count) {
  if (gold < 0 || gold >= n_ || predicted < 0 || predicted >= n_) {
    return absl::InvalidArgumentError(absl::StrCat("label pair (", gold, ", ",
                                                   predicted, ") outside the ",
                                                   n_, " classes"));
  }
  if (count < 0) {
    return absl::InvalidArgumentError(absl::StrCat("negative count ", count));
  }
  counts_[static_cast<size_t>(gold) * n_ + predicted] += count;
  return absl::OkStatus();
}

absl::Status ConfusionMatrix::AddLabels(const Labels& gold,
                                        const Labels& predicted) {
  if (gold.size() != predicted.size()) {
    return absl::InvalidArgumentError(absl::StrCat(
        gold.size(), " gold labels but ", predicted.size(), " predicted"));
  }
  for (size_t t = 0; t < gold.size(); ++t) {
    if (gold[t] < 0 || gold[t] >= n_ || predicted[t] < 0 ||
        predicted[t] >= n_) {
      return absl::InvalidArgumentError(
          absl::StrCat("step ", t, ": label pair (", gold[t], ", ",
                       predicted[t], ") outside the ", n_, " classes"));
    }
  }
  for (size_t t = 0; t < gold.size(); ++t) {
    ++counts_[static_cast<size_t>(gold[t]) * n_ + predicted[t]];
  }
  return absl::OkStatus();
}

absl::Status ConfusionMatrix::Merge(const ConfusionMatrix& other) {
  if (other.n_ != n_) {
    return absl::InvalidArgumentError(absl::StrCat(
        "merging a ", other.n_, "-class matrix into a ", n_, "-class one"));
  }
  for (size_t i = 0; i < counts_.size(); ++i) counts_[i] += other.counts_[i];
  return absl::OkStatus();
}

std::vector<std::vector<double>> ConfusionMatrix::RowNormalised() const {
  std::vector<std::vector<double>> rows(n_, std::vector<double>(n_, 0.0));
  for (int g = 0; g < n_; ++g) {
    const int64_t total = RowTotal(g);
    if (total == 0) continue;
    for (int p = 0; p < n_; ++p) {
      rows[g][p] = static_cast<double>(at(g, p)) / static_cast<double>(total);
    }
  }
  return rows;
}

std::vector<std::vector<int64_t>> ConfusionMatrix::Rows() const {
  std::vector<std::vector<int64_t>> rows(n_, std::vector<int64_t>(n_, 0));
  for (int g = 0; g < n_; ++g) {
    for (int p = 0; p < n_; ++p) rows[g][p] = at(g, p);
  }
  return rows;
}

std::vector<ClassScores> ScoreClasses(const ConfusionMatrix& m) {
  std::vector<ClassScores> scores(m.size());
  for (int c = 0; c < m.size(); ++c) {
    const double tp = static_cast<double>(m.at(c, c));
    const double fp = static_cast<double>(m.ColumnTotal(c)) - tp;
    const double fn = static_cast<double>(m.RowTotal(c)) - tp;
    ClassScores& s = scores[c];
    s.support = m.RowTotal(c);
    s.present = tp + fp + fn > 0;
    s.precision = tp + fp > 0 ? tp / (tp + fp) : 0.0;
    s.recall = tp + fn > 0 ? tp / (tp + fn) : 0.0;
    s.f1 = s.precision + s.recall > 0
               ? 2 * s.precision * s.recall / (s.precision + s.recall)
               : 0.0;
  }
  return scores;
}

MeanStd Summarise(const std::vector<double>& values) {
  MeanStd out;
  out.n = static_cast<int>(values.size());
  if (values.empty()) return out;
  double sum = 0;
  for (double v : values) sum += v;
  out.mean = sum / out.n;
  if (out.n < 2) return out;
  double squares = 0;
  for (double v : values) squares += (v - out.mean) * (v - out.mean);
  out.std = std::sqrt(squares / (out.n - 1));
  return out;
}

std::pair<double, double> MeanMedian(std::vector<double> values) {
  if (values.empty()) return {0, 0};
  double sum = 0;
  for (double v : values) sum += v;
  std::sort(values.begin(), values.end());
  const size_t n = values.size();
  const double median =
      n % 2 == 1 ? values[n / 2] : (values[n / 2 - 1] + values[n / 2]) / 2;
  return {sum / static_cast<double>(n), median};
}

}  // namespace wentwrong::eval
