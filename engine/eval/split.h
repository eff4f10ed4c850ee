// Random train/test splits of a data set's episodes, as in the paper's
// protocol (ten random 80/20 splits).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/statusor.h"

namespace wentwrong::eval {

struct SplitOptions {
  // Number of splits (default 10, as in the paper).
  int splits = 10;
  // Fraction of the episodes used for training (default 0.8); in (0, 1).
  double train_fraction = 0.8;
  // Seed of the shuffles (default 1). Split k of seed s is the same on every
  // platform and whatever the other options of the run.
  uint64_t seed = 1;
  // Stratify by cause (default true): the episodes of each cause are
  // shuffled and split on their own, round(fraction * n) of them for
  // training but at least one of every cause in training and, for a cause
  // with two or more episodes, at least one in test. Without stratification
  // all episodes are shuffled together and round(fraction * N) train.
  bool stratify = true;
};

struct Split {
  std::vector<int> train;  // episode indices, ascending
  std::vector<int> test;   // episode indices, ascending
};

// The splits of episodes whose causes are `causes` (one string per episode,
// in data set order). InvalidArgument for fewer than two episodes, a
// fraction outside (0, 1), fewer than one split, or a split that would
// leave training or test empty.
[[nodiscard]] absl::StatusOr<std::vector<Split>> MakeSplits(
    const std::vector<std::string>& causes, const SplitOptions& options);

// A platform-independent 64-bit generator (SplitMix64), for shuffles whose
// results must not depend on the standard library.
class SplitMix64 {
 public:
  explicit SplitMix64(uint64_t seed) : state_(seed) {}
  uint64_t Next();
  // Uniform in [0, n), n >= 1 (rejection sampling, no modulo bias).
  uint64_t Below(uint64_t n);

 private:
  uint64_t state_;
};

// Fisher–Yates shuffle driven by `rng`.
void Shuffle(std::vector<int>& items, SplitMix64& rng);

}  // namespace wentwrong::eval
