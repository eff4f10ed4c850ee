// Synthesised microphone audio for simulated episodes: room noise always,
// the arm's motor ego noise while it moves, and the impacts of drops,
// set-downs and collapses. docs/sound.md ("Synthesised audio") describes
// the models.
#pragma once

#include <cstdint>
#include <vector>

#include "sim/random.h"

namespace wentwrong::sim {

// Every field has the documented default. Levels are fractions of full
// scale (RMS).
struct AudioSynthOptions {
  uint32_t sample_rate_hz = 16000;
  double room_noise_rms = 0.002;
  // Motor noise at full effort: a hum with harmonics plus band-limited
  // noise; its fundamental varies per episode.
  double ego_rms = 0.03;
  double ego_hum_min_hz = 90.0;
  double ego_hum_max_hz = 160.0;
  // An impact: a broadband click that decays exponentially, with a few
  // resonances; peak level and decay drawn per impact.
  double impact_min_peak = 0.15;
  double impact_max_peak = 0.7;
  double impact_min_decay_s = 0.03;
  double impact_max_decay_s = 0.12;
};

// What sounds in an episode, on the 10 Hz step grid.
struct AudioScene {
  double step_seconds = 0.1;
  // Per step, how hard the motors work, 0 (still) .. 1.
  std::vector<double> ego_effort;
  // Impacts: time (s) and strength (0..1, scales the peak).
  struct Impact {
    double t = 0.0;
    double strength = 1.0;
  };
  std::vector<Impact> impacts;
};

// The episode's audio, ego_effort.size() * step_seconds long, as PCM16
// samples, mono. Deterministic for the state of `rng`.
std::vector<int16_t> SynthesizeAudio(const AudioScene& scene,
                                     const AudioSynthOptions& options,
                                     Rng& rng);

}  // namespace wentwrong::sim
