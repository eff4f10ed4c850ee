#include "sim/sound_scenes.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_format.h"
#include "sim/random.h"

namespace wentwrong::sim {
namespace {

// Per step effort in runs: still, fingers only, or moving.
std::vector<double> EffortRuns(const SoundSceneOptions& o, Rng& rng) {
  std::vector<double> effort;
  while (static_cast<int>(effort.size()) < o.steps_per_scene) {
    const int run = rng.UniformInt(o.min_run_steps, o.max_run_steps);
    const double u = rng.Uniform();
    const double e =
        u < 0.35 ? 0.0 : (u < 0.5 ? 0.5 : rng.Uniform(o.min_effort, 1.0));
    for (int i = 0; i < run; ++i) effort.push_back(e);
  }
  effort.resize(std::max(0, o.steps_per_scene));
  return effort;
}

void AddScene(const SoundSceneOptions& o, const fusion::SoundOptions& sound,
              int scene, uint64_t seed, std::vector<SoundWindow>* out) {
  Rng rng(MixSeed(seed, static_cast<uint64_t>(scene)));
  const int kind = scene % 4;  // quiet, ego, impacts, impacts over ego
  AudioScene audio;
  const int steps = std::max(0, o.steps_per_scene);
  if (kind == 1 || kind == 3) {
    audio.ego_effort = EffortRuns(o, rng);
  } else {
    audio.ego_effort.assign(steps, 0.0);
  }
  std::vector<bool> impact(steps, false);
  if (kind >= 2) {
    for (int s = 0; s < steps; ++s) {
      if (!rng.Bernoulli(o.impact_prob)) continue;
      impact[s] = true;
      audio.impacts.push_back({(s + rng.Uniform()) * audio.step_seconds,
                               rng.Uniform(o.min_impact_strength, 1.0)});
    }
  }
  const std::vector<int16_t> pcm = SynthesizeAudio(audio, o.audio, rng);

  fusion::SoundStream stream(sound, o.audio.sample_rate_hz);
  const size_t chunk = static_cast<size_t>(std::max(1, o.chunk_samples));
  std::vector<float> samples;
  for (size_t begin = 0; begin < pcm.size(); begin += chunk) {
    const size_t end = std::min(pcm.size(), begin + chunk);
    samples.assign(end - begin, 0.0f);
    for (size_t i = begin; i < end; ++i) {
      samples[i - begin] = static_cast<float>(pcm[i]) / 32768.0f;
    }
    stream.Push(static_cast<double>(begin) / o.audio.sample_rate_hz, samples);
  }
  int last_impact = -1000000;
  for (int s = 0; s < steps; ++s) {
    SoundWindow w;
    w.scene = scene;
    w.step = s;
    if (impact[s]) {
      w.truth = SoundTruth::kDrop;
      last_impact = s;
    } else if (s - last_impact <= o.tail_steps) {
      w.truth = SoundTruth::kTail;
    } else if (audio.ego_effort[s] > 0.0) {
      w.truth = SoundTruth::kEgo;
    } else {
      w.truth = SoundTruth::kQuiet;
    }
    w.features =
        stream.Fragment(s * audio.step_seconds, (s + 1) * audio.step_seconds);
    out->push_back(std::move(w));
  }
}

}  // namespace

std::vector<SoundWindow> MakeSoundWindows(const SoundSceneOptions& options,
                                          const fusion::SoundOptions& sound,
                                          uint64_t seed) {
  std::vector<SoundWindow> windows;
  for (int scene = 0; scene < options.scenes; ++scene) {
    AddScene(options, sound, scene, seed, &windows);
  }
  return windows;
}

bool HeldOut(int scene, double share) {
  if (share <= 0.0) return false;
  if (share >= 1.0) return true;
  return std::floor((scene + 1) * share) > std::floor(scene * share);
}

std::vector<fusion::SoundExample> SoundExamples(
    const std::vector<SoundWindow>& windows, double holdout_share,
    bool held_out) {
  std::vector<fusion::SoundExample> examples;
  for (const SoundWindow& w : windows) {
    if (HeldOut(w.scene, holdout_share) != held_out) continue;
    if (!w.features.has_value()) continue;
    if (w.truth == SoundTruth::kDrop) {
      examples.push_back({*w.features, v1::SOUND_CLASS_DROP});
    } else if (w.truth == SoundTruth::kEgo) {
      examples.push_back({*w.features, v1::SOUND_CLASS_EGO_NOISE});
    }
  }
  return examples;
}

double SoundConfusion::accuracy() const {
  int right = 0, all = 0;
  // Truth row -> the verdict column that is right for it.
  const int right_column[3] = {0, 2, 1};
  for (int t = 0; t < 3; ++t) {
    for (int v = 0; v < 3; ++v) {
      all += counts[t][v];
      if (v == right_column[t]) right += counts[t][v];
    }
  }
  return all == 0 ? 0.0 : static_cast<double>(right) / all;
}

std::string SoundConfusion::Format() const {
  static constexpr const char* kRows[kSoundTruths] = {
      "quiet", "ego noise", "drop", "tail (not scored)"};
  std::string text = absl::StrFormat("%-18s %9s %9s %9s\n", "truth \\ verdict",
                                     "no sound", "drop", "ego noise");
  for (int t = 0; t < kSoundTruths; ++t) {
    text += absl::StrFormat("%-18s %9d %9d %9d\n", kRows[t], counts[t][0],
                            counts[t][1], counts[t][2]);
  }
  return text;
}

SoundConfusion EvaluateSound(const fusion::SoundClassifier& classifier,
                             const std::vector<SoundWindow>& windows,
                             double holdout_share) {
  SoundConfusion confusion;
  for (const SoundWindow& w : windows) {
    if (!HeldOut(w.scene, holdout_share)) continue;
    int column = 0;
    if (w.features.has_value()) {
      column = classifier.Classify(*w.features) == v1::SOUND_CLASS_DROP ? 1 : 2;
    }
    ++confusion.counts[static_cast<int>(w.truth)][column];
  }
  return confusion;
}

}  // namespace wentwrong::sim
