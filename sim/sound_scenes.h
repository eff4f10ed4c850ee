// Labelled tick windows of synthesised audio (SynthesizeAudio), for
// training and measuring the sound classifier (engine/fusion/sound.h).
// Scenes cycle through four kinds: quiet, ego noise at various efforts,
// impacts alone and impacts over ego noise. Each 0.1 s step is a window;
// its features come from SoundStream, framed exactly as in serving.
// docs/sound.md describes the scenes and labels.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "engine/fusion/sound.h"
#include "sim/audio_synth.h"

namespace wentwrong::sim {

// Every field has the documented default.
struct SoundSceneOptions {
  int scenes = 200;
  int steps_per_scene = 40;  // 4 s at 10 Hz
  // Chance per step of an impact in scenes with impacts; its strength is
  // uniform in [min_impact_strength, 1] and its time uniform in the step.
  double impact_prob = 0.2;
  double min_impact_strength = 0.2;
  // Ego noise comes in runs of min_run..max_run steps: still, fingers only
  // (effort 0.5) or the arm moving (effort uniform in [min_effort, 1]).
  int min_run_steps = 5;
  int max_run_steps = 15;
  double min_effort = 0.3;
  // Steps this close after an impact (without one of their own) hold its
  // decaying tail; they are labelled kTail, neither trained on nor scored.
  int tail_steps = 3;
  // Audio is pushed to the stream in chunks of this many samples.
  int chunk_samples = 1024;
  AudioSynthOptions audio;
};

// What a window truly holds.
enum class SoundTruth { kQuiet = 0, kEgo = 1, kDrop = 2, kTail = 3 };
inline constexpr int kSoundTruths = 4;

struct SoundWindow {
  int scene = 0;
  int step = 0;
  SoundTruth truth = SoundTruth::kQuiet;
  // SoundStream::Fragment of the window; none if too few loud frames.
  std::optional<std::vector<float>> features;
};

// The windows of options.scenes scenes; scene i is drawn from
// MixSeed(seed, i), so a scene does not depend on the count.
// `sound` gives the framing (it should pass ValidateSoundOptions).
std::vector<SoundWindow> MakeSoundWindows(const SoundSceneOptions& options,
                                          const fusion::SoundOptions& sound,
                                          uint64_t seed);

// Whether scene i is held out for testing: an even spread of `share` of
// the scenes (share <= 0: none; >= 1: all).
bool HeldOut(int scene, double share);

// The training examples of `windows` (held out or not as `held_out`): the
// windows with a fragment whose truth is kDrop (label DROP) or kEgo
// (EGO_NOISE).
std::vector<fusion::SoundExample> SoundExamples(
    const std::vector<SoundWindow>& windows, double holdout_share,
    bool held_out);

// Counts by truth (rows: quiet, ego, drop, tail) and verdict (columns:
// NO_SOUND, DROP, EGO_NOISE) of the classifier on the held-out windows; a
// window without a fragment is NO_SOUND by the energy rule.
struct SoundConfusion {
  std::array<std::array<int, 3>, kSoundTruths> counts{};
  // Share of the quiet, ego and drop windows classified as their truth
  // (tails are not scored); 0 without any.
  double accuracy() const;
  // The matrix as aligned text lines.
  std::string Format() const;
};

SoundConfusion EvaluateSound(const fusion::SoundClassifier& classifier,
                             const std::vector<SoundWindow>& windows,
                             double holdout_share);

}  // namespace wentwrong::sim
