// A small generic data set with a planted signal, for train and eval tests:
// classes SAFE, UP and DOWN; numeric features "a" and "b" (noise); from the
// onset step of an UP episode "a" rises by 3, of a DOWN episode "b" does.
#pragma once

#include <random>
#include <string>

#include "absl/strings/str_cat.h"
#include "engine/data/dataset.h"

namespace wentwrong::testing {

inline Dataset ToyDataset(int per_class = 6, int steps = 24,
                          uint32_t seed = 7) {
  Dataset d;
  d.info.set_name("toy");
  d.info.set_observation_kind("generic");
  for (const char* c : {"SAFE", "UP", "DOWN"}) d.info.add_classes(c);
  d.info.add_numeric_names("a");
  d.info.add_numeric_names("b");
  std::mt19937 rng(seed);
  std::normal_distribution<double> noise(0, 0.3);
  int n = 0;
  for (int c = 0; c < 3; ++c) {
    for (int k = 0; k < per_class; ++k, ++n) {
      Episode e;
      e.info.set_id(absl::StrCat("ep", n));
      e.info.set_scenario("toy");
      e.info.set_cause(d.info.classes(c));
      e.info.set_steps(steps);
      const int onset = c == 0 ? steps : steps / 3 + k % 4;
      if (c != 0) {
        e.info.set_onset_step(onset);
        e.info.set_onset_t(0.1 * onset);
      }
      for (int t = 0; t < steps; ++t) {
        v1::EpisodeStep s;
        s.mutable_observation()->set_t(0.1 * t);
        auto* g = s.mutable_observation()->mutable_generic();
        const bool on = t >= onset;
        (*g->mutable_numeric())["a"] = noise(rng) + (on && c == 1 ? 3 : 0);
        (*g->mutable_numeric())["b"] = noise(rng) + (on && c == 2 ? 3 : 0);
        s.set_label(on ? d.info.classes(c) : "SAFE");
        e.steps.push_back(std::move(s));
      }
      d.episodes.push_back(std::move(e));
    }
  }
  return d;
}

}  // namespace wentwrong::testing
