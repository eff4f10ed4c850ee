#include "engine/eval/split.h"

#include <algorithm>
#include <cmath>
#include <map>

#include "absl/strings/str_cat.h"

namespace wentwrong::eval {

uint64_t SplitMix64::Next() {
  uint64_t z = (state_ += 0x9E3779B97F4A7C15ull);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

uint64_t SplitMix64::Below(uint64_t n) {
  const uint64_t limit = UINT64_MAX - UINT64_MAX % n;
  uint64_t x;
  do {
    x = Next();
  } while (x >= limit);
  return x % n;
}

void Shuffle(std::vector<int>& items, SplitMix64& rng) {
  for (size_t i = items.size(); i > 1; --i) {
    std::swap(items[i - 1], items[rng.Below(i)]);
  }
}

namespace {

// How many of n items train: round(fraction * n), clamped so that training
// gets one and, when n >= 2, test gets one.
int TrainCount(int n, double fraction) {
  int k = static_cast<int>(std::lround(fraction * n));
  if (n >= 2) k = std::clamp(k, 1, n - 1);
  return std::clamp(k, 1, n);
}

}  // namespace

absl::StatusOr<std::vector<Split>> MakeSplits(
    const std::vector<std::string>& causes, const SplitOptions& options) {
  if (causes.size() < 2) {
    return absl::InvalidArgumentError(absl::StrCat(
        "a split needs at least 2 episodes, the data set has ", causes.size()));
  }
  if (!(options.train_fraction > 0 && options.train_fraction < 1)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "train fraction ", options.train_fraction, " is not in (0, 1)"));
  }
  if (options.splits < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("splits is ", options.splits, ", at least 1 needed"));
  }
  // Groups in a fixed order (by cause name), members in data set order.
  std::map<std::string, std::vector<int>> groups;
  for (int i = 0; i < static_cast<int>(causes.size()); ++i) {
    groups[options.stratify ? causes[i] : std::string()].push_back(i);
  }
  std::vector<Split> splits;
  for (int k = 0; k < options.splits; ++k) {
    SplitMix64 rng(options.seed * 0x100000001B3ull + static_cast<uint64_t>(k));
    Split split;
    for (auto& [cause, members] : groups) {
      std::vector<int> order = members;
      Shuffle(order, rng);
      const int train =
          TrainCount(static_cast<int>(order.size()), options.train_fraction);
      split.train.insert(split.train.end(), order.begin(),
                         order.begin() + train);
      split.test.insert(split.test.end(), order.begin() + train, order.end());
    }
    std::sort(split.train.begin(), split.train.end());
    std::sort(split.test.begin(), split.test.end());
    if (split.test.empty()) {
      return absl::InvalidArgumentError(absl::StrCat(
          "split ", k, " leaves no test episode (", causes.size(),
          " episodes, train fraction ", options.train_fraction, ")"));
    }
    splits.push_back(std::move(split));
  }
  return splits;
}

}  // namespace wentwrong::eval
