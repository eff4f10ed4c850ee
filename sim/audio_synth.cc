#include "sim/audio_synth.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <numbers>

namespace wentwrong::sim {
namespace {

constexpr double kTwoPi = 2.0 * std::numbers::pi;

// A biquad band-pass (RBJ cookbook, constant 0 dB peak gain), run in direct
// form I.
class BandPass {
 public:
  BandPass(double centre_hz, double q, double sample_rate_hz) {
    const double w0 = kTwoPi * centre_hz / sample_rate_hz;
    const double alpha = std::sin(w0) / (2.0 * q);
    const double a0 = 1.0 + alpha;
    b0_ = alpha / a0;
    b2_ = -alpha / a0;
    a1_ = -2.0 * std::cos(w0) / a0;
    a2_ = (1.0 - alpha) / a0;
  }
  double Run(double x) {
    const double y = b0_ * x + b2_ * x2_ - a1_ * y1_ - a2_ * y2_;
    x2_ = x1_;
    x1_ = x;
    y2_ = y1_;
    y1_ = y;
    return y;
  }

 private:
  double b0_ = 0.0, b2_ = 0.0, a1_ = 0.0, a2_ = 0.0;
  double x1_ = 0.0, x2_ = 0.0, y1_ = 0.0, y2_ = 0.0;
};

// Standard normal draws two at a time: Box-Muller gives a pair from two
// uniforms (Rng::Normal keeps one of them).
class NormalPairs {
 public:
  explicit NormalPairs(Rng& rng) : rng_(rng) {}
  double Next() {
    if (has_spare_) {
      has_spare_ = false;
      return spare_;
    }
    const double r = std::sqrt(-2.0 * std::log(1.0 - rng_.Uniform()));
    const double a = kTwoPi * rng_.Uniform();
    spare_ = r * std::sin(a);
    has_spare_ = true;
    return r * std::cos(a);
  }

 private:
  Rng& rng_;
  double spare_ = 0.0;
  bool has_spare_ = false;
};

double Rms(const std::vector<double>& x) {
  if (x.empty()) return 0.0;
  double sum = 0.0;
  for (const double v : x) sum += v * v;
  return std::sqrt(sum / static_cast<double>(x.size()));
}

// The motor noise at full effort, ego_rms RMS over the episode: a hum of
// four harmonics on a fundamental drawn per episode (with a slow wobble),
// plus noise band-passed around a centre drawn per episode.
std::vector<double> EgoNoise(size_t n, const AudioSynthOptions& options,
                             Rng& rng, NormalPairs& normal) {
  const double rate = options.sample_rate_hz;
  const double f0 = rng.Uniform(options.ego_hum_min_hz, options.ego_hum_max_hz);
  constexpr int kHarmonics = 4;
  // sin(k theta + phase) = sin(k theta) cos(phase) + cos(k theta) sin(phase)
  std::array<double, kHarmonics> sin_weight{}, cos_weight{};
  for (int k = 0; k < kHarmonics; ++k) {
    const double amplitude = rng.Uniform(0.5, 1.0) / (k + 1);
    const double phase = rng.Uniform(0.0, kTwoPi);
    sin_weight[k] = amplitude * std::cos(phase);
    cos_weight[k] = amplitude * std::sin(phase);
  }
  const double wobble_hz = rng.Uniform(0.5, 2.0);
  const double wobble_depth = rng.Uniform(0.005, 0.02);
  const double noise_centre_hz =
      std::min(rng.Uniform(500.0, 2000.0), 0.4 * rate);
  BandPass band(noise_centre_hz, 0.8, rate);

  std::vector<double> hum(n), noise(n);
  double theta = 0.0;
  for (size_t i = 0; i < n; ++i) {
    const double t = static_cast<double>(i) / rate;
    const double f =
        f0 * (1.0 + wobble_depth * std::sin(kTwoPi * wobble_hz * t));
    theta = std::fmod(theta + kTwoPi * f / rate, kTwoPi);
    // The harmonics by the angle-addition recurrence from sin and cos of
    // the fundamental.
    const double s1 = std::sin(theta), c1 = std::cos(theta);
    double sk = s1, ck = c1, h = 0.0;
    for (int k = 0; k < kHarmonics; ++k) {
      h += sin_weight[k] * sk + cos_weight[k] * ck;
      const double next_s = sk * c1 + ck * s1;
      ck = ck * c1 - sk * s1;
      sk = next_s;
    }
    hum[i] = h;
    noise[i] = band.Run(normal.Next());
  }
  // Hum and noise share the power 60:40 at full effort.
  const double hum_rms = Rms(hum), noise_rms = Rms(noise);
  const double hum_gain =
      hum_rms > 0.0 ? options.ego_rms * std::sqrt(0.6) / hum_rms : 0.0;
  const double noise_gain =
      noise_rms > 0.0 ? options.ego_rms * std::sqrt(0.4) / noise_rms : 0.0;
  for (size_t i = 0; i < n; ++i) {
    hum[i] = hum_gain * hum[i] + noise_gain * noise[i];
  }
  return hum;
}

// Adds one impact starting at sample `start`: a 1 ms attack, then a
// broadband click decaying three times faster than the impact and three
// damped resonances, peaking near `peak`.
void AddImpact(std::vector<double>& out, size_t start, double peak,
               double decay_s, double sample_rate_hz, Rng& rng,
               NormalPairs& normal) {
  constexpr int kModes = 3;
  std::array<double, kModes> freq{}, weight{}, mode_decay{}, phase{};
  double weight_sum = 0.0;
  const double max_mode_hz = std::min(4000.0, 0.45 * sample_rate_hz);
  for (int m = 0; m < kModes; ++m) {
    freq[m] = rng.Uniform(250.0, max_mode_hz);
    weight[m] = rng.Uniform(0.3, 1.0);
    mode_decay[m] = decay_s * rng.Uniform(0.5, 1.5);
    phase[m] = rng.Uniform(0.0, kTwoPi);
    weight_sum += weight[m];
  }
  const double click_decay_s = decay_s / 3.0;
  const double attack_s = 0.001;
  const size_t length = std::min(
      out.size() - start, static_cast<size_t>(6.0 * decay_s * sample_rate_hz));
  for (size_t i = 0; i < length; ++i) {
    const double t = static_cast<double>(i) / sample_rate_hz;
    const double attack = std::min(1.0, t / attack_s);
    double s = 0.5 * std::exp(-t / click_decay_s) *
               std::clamp(0.5 * normal.Next(), -1.0, 1.0);
    for (int m = 0; m < kModes; ++m) {
      s += 0.5 * weight[m] / weight_sum * std::exp(-t / mode_decay[m]) *
           std::sin(kTwoPi * freq[m] * t + phase[m]);
    }
    out[start + i] += peak * attack * s;
  }
}

}  // namespace

std::vector<int16_t> SynthesizeAudio(const AudioScene& scene,
                                     const AudioSynthOptions& options,
                                     Rng& rng) {
  const double rate = options.sample_rate_hz;
  if (rate <= 0.0 || scene.step_seconds <= 0.0) return {};
  const double duration =
      static_cast<double>(scene.ego_effort.size()) * scene.step_seconds;
  const size_t n = static_cast<size_t>(std::llround(duration * rate));
  if (n == 0) return {};

  NormalPairs normal(rng);
  // Motor noise only when the motors ever run (it is the costly part).
  const bool ego = std::any_of(scene.ego_effort.begin(), scene.ego_effort.end(),
                               [](double e) { return e > 0.0; });
  std::vector<double> mix =
      ego ? EgoNoise(n, options, rng, normal) : std::vector<double>(n, 0.0);
  // The effort follows the step values through a 20 ms one-pole smoother,
  // so motors start and stop without clicks.
  const double smooth = 1.0 - std::exp(-1.0 / (0.02 * rate));
  double effort = scene.ego_effort.front();
  for (size_t i = 0; i < n; ++i) {
    const size_t step =
        std::min(scene.ego_effort.size() - 1,
                 static_cast<size_t>(static_cast<double>(i) / rate /
                                     scene.step_seconds));
    const double target = std::clamp(scene.ego_effort[step], 0.0, 1.0);
    effort += smooth * (target - effort);
    mix[i] = effort * mix[i] + options.room_noise_rms * normal.Next();
  }
  for (const AudioScene::Impact& impact : scene.impacts) {
    if (!(impact.t >= 0.0) || impact.t >= duration) continue;
    const size_t start =
        std::min(n - 1, static_cast<size_t>(std::llround(impact.t * rate)));
    const double peak =
        std::clamp(impact.strength, 0.0, 1.0) *
        rng.Uniform(options.impact_min_peak, options.impact_max_peak);
    const double decay_s =
        rng.Uniform(options.impact_min_decay_s, options.impact_max_decay_s);
    AddImpact(mix, start, peak, decay_s, rate, rng, normal);
  }

  std::vector<int16_t> pcm(n);
  for (size_t i = 0; i < n; ++i) {
    pcm[i] = static_cast<int16_t>(
        std::lround(std::clamp(mix[i], -1.0, 1.0) * 32767.0));
  }
  return pcm;
}

}  // namespace wentwrong::sim
