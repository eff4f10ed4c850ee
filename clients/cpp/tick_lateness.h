// How late the load generator's own ticks were: a histogram of bounded
// size (buckets 10 % wide from 1 µs to over 100 s), so that a run of any
// length keeps a few hundred counters, not one value per tick.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>

namespace wentwrong::client {

class TickLateness {
 public:
  // A tick that ran `seconds` after it was due (<= 0: on time).
  void Add(double seconds) {
    ++count_;
    max_ = std::max(max_, seconds);
    counts_[Bucket(seconds)]++;
  }
  void Merge(const TickLateness& other) {
    count_ += other.count_;
    max_ = std::max(max_, other.max_);
    for (size_t i = 0; i < counts_.size(); ++i) counts_[i] += other.counts_[i];
  }
  uint64_t count() const { return count_; }
  double max_seconds() const { return max_; }
  // The q-quantile (0..1), to the upper edge of its bucket (10 % above the
  // value at most); 0 with no tick or when it lies within 1 µs.
  double Quantile(double q) const {
    if (count_ == 0) return 0;
    const uint64_t rank = std::min<uint64_t>(
        count_ - 1, static_cast<uint64_t>(q * static_cast<double>(count_)));
    uint64_t seen = 0;
    for (size_t i = 0; i < counts_.size(); ++i) {
      seen += counts_[i];
      if (seen > rank) {
        return i == 0 ? 0 : std::min(max_, kFirst * std::pow(kRatio, i));
      }
    }
    return max_;
  }

 private:
  static constexpr double kFirst = 1e-6;
  static constexpr double kRatio = 1.1;
  static constexpr size_t kBuckets = 200;  // 1 µs · 1.1^199: 1.8e2 s

  static size_t Bucket(double seconds) {
    if (!(seconds > kFirst)) return 0;
    const double i = std::ceil(std::log(seconds / kFirst) / std::log(kRatio));
    return static_cast<size_t>(std::clamp(i, 1.0, kBuckets - 1.0));
  }

  std::array<uint64_t, kBuckets> counts_{};
  uint64_t count_ = 0;
  double max_ = 0;
};

}  // namespace wentwrong::client
