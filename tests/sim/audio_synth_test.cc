#include "sim/audio_synth.h"

#include "gtest/gtest.h"

#include <cmath>
#include <cstdint>
#include <vector>

#include "sim/random.h"

namespace wentwrong::sim {
namespace {

double Rms(const std::vector<int16_t>& pcm, size_t begin, size_t end) {
  double sum = 0.0;
  for (size_t i = begin; i < end; ++i) {
    const double v = pcm[i] / 32767.0;
    sum += v * v;
  }
  return std::sqrt(sum / static_cast<double>(end - begin));
}

AudioScene Scene(int steps, double effort) {
  AudioScene scene;
  scene.ego_effort.assign(steps, effort);
  return scene;
}

TEST(AudioSynthTest, LengthFollowsTheSteps) {
  Rng rng(1);
  const AudioSynthOptions options;
  EXPECT_EQ(SynthesizeAudio(Scene(25, 0.0), options, rng).size(), 40000u);
  EXPECT_TRUE(SynthesizeAudio(Scene(0, 0.0), options, rng).empty());
}

TEST(AudioSynthTest, DeterministicForTheRngState) {
  AudioScene scene = Scene(10, 0.5);
  scene.impacts.push_back({0.3, 1.0});
  Rng a(7), b(7), c(8);
  const AudioSynthOptions options;
  const auto x = SynthesizeAudio(scene, options, a);
  EXPECT_EQ(x, SynthesizeAudio(scene, options, b));
  EXPECT_NE(x, SynthesizeAudio(scene, options, c));
}

TEST(AudioSynthTest, LevelsMatchTheOptions) {
  const AudioSynthOptions options;
  Rng rng(3);
  const auto quiet = SynthesizeAudio(Scene(10, 0.0), options, rng);
  EXPECT_NEAR(Rms(quiet, 0, quiet.size()), options.room_noise_rms,
              0.2 * options.room_noise_rms);
  const auto ego = SynthesizeAudio(Scene(10, 1.0), options, rng);
  EXPECT_NEAR(Rms(ego, 0, ego.size()), options.ego_rms, 0.1 * options.ego_rms);
  // Half effort, half the level.
  const auto half = SynthesizeAudio(Scene(10, 0.5), options, rng);
  EXPECT_NEAR(Rms(half, 0, half.size()), 0.5 * options.ego_rms,
              0.1 * options.ego_rms);
}

TEST(AudioSynthTest, EffortFollowsTheSteps) {
  AudioScene scene = Scene(20, 0.0);
  for (int i = 10; i < 20; ++i) scene.ego_effort[i] = 1.0;
  Rng rng(4);
  const auto pcm = SynthesizeAudio(scene, AudioSynthOptions(), rng);
  // The first second is room noise only; the second is loud.
  EXPECT_LT(Rms(pcm, 0, 15000), 0.005);
  EXPECT_GT(Rms(pcm, 17000, 32000), 0.02);
}

TEST(AudioSynthTest, AnImpactIsLoudAndDecays) {
  AudioScene scene = Scene(10, 0.0);
  scene.impacts.push_back({0.5, 1.0});
  // Out of range impacts are ignored.
  scene.impacts.push_back({-1.0, 1.0});
  scene.impacts.push_back({5.0, 1.0});
  Rng rng(5);
  const AudioSynthOptions options;
  const auto pcm = SynthesizeAudio(scene, options, rng);
  const double before = Rms(pcm, 0, 7900);
  const double onset = Rms(pcm, 8000, 8400);  // 25 ms after the impact
  const double late = Rms(pcm, 15000, 16000);
  EXPECT_LT(before, 0.005);
  EXPECT_GT(onset, 0.03);
  EXPECT_LT(late, 0.2 * onset);
  int peak = 0;
  for (size_t i = 8000; i < 8800; ++i) peak = std::max(peak, std::abs(pcm[i]));
  EXPECT_LE(peak / 32767.0, options.impact_max_peak);
}

TEST(AudioSynthTest, OtherSampleRates) {
  AudioSynthOptions options;
  options.sample_rate_hz = 8000;
  Rng rng(6);
  AudioScene scene = Scene(10, 1.0);
  scene.impacts.push_back({0.2, 0.5});
  const auto pcm = SynthesizeAudio(scene, options, rng);
  ASSERT_EQ(pcm.size(), 8000u);
  EXPECT_GT(Rms(pcm, 0, pcm.size()), 0.02);
}

}  // namespace
}  // namespace wentwrong::sim
