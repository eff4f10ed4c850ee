// Deterministic sampling for the simulator. Every draw is a well-defined
// transform of std::mt19937_64's output (whose sequence the standard fixes),
// so a seed gives the same episodes on every toolchain; the std::
// distributions are avoided because their algorithms are implementation
// defined.
#pragma once

#include <cstdint>
#include <random>

namespace wentwrong::sim {

class Rng {
 public:
  explicit Rng(uint64_t seed) : engine_(seed) {}

  // A uniform draw in [0, 1) with 53 random bits.
  double Uniform();
  // A uniform draw in [lo, hi).
  double Uniform(double lo, double hi) { return lo + (hi - lo) * Uniform(); }
  // A uniform integer in [lo, hi] (inclusive); lo when hi < lo.
  int UniformInt(int lo, int hi);
  // True with probability p (p <= 0 never, p >= 1 always).
  bool Bernoulli(double p) { return Uniform() < p; }
  // A normal draw (Box-Muller on two uniforms).
  double Normal(double mean, double stddev);
  // +1 or -1 with equal probability.
  double Sign() { return Bernoulli(0.5) ? 1.0 : -1.0; }

 private:
  std::mt19937_64 engine_;
};

// A well-mixed seed for stream `stream` of a run seeded with `seed`
// (splitmix64 of both), so that episode i's draws do not depend on how many
// draws other episodes made or on which thread simulated them.
uint64_t MixSeed(uint64_t seed, uint64_t stream);

}  // namespace wentwrong::sim
