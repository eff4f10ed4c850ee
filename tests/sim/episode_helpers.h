// Helpers of the simulator's tests: one episode of a scenario and cause
// with the default options, and an object's index in its observations.
#pragma once

#include <cstdint>
#include <string>

#include "gtest/gtest.h"
#include "sim/simulator.h"

namespace wentwrong::sim {

inline SimulatedEpisode RunEpisode(Scenario scenario, Cause cause,
                                   uint64_t seed, bool offset_tower = false) {
  const SimulatorOptions o;
  Rng rng(seed);
  auto spec = SampleEpisode(scenario, cause, offset_tower, o.world,
                            o.intervention, o.tower, rng);
  EXPECT_TRUE(spec.ok()) << spec.status();
  auto e = SimulateEpisode(*spec, o, seed + 100, "test");
  EXPECT_TRUE(e.ok()) << e.status();
  return *std::move(e);
}

// The index of object `id` in the episode's first observation, or -1.
inline int ObjectIndex(const Episode& e, const std::string& id) {
  const auto& m = e.steps.front().observation().manipulation();
  for (int i = 0; i < m.objects_size(); ++i) {
    if (m.objects(i).id() == id) return i;
  }
  return -1;
}

}  // namespace wentwrong::sim
