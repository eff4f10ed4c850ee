// MFCC of audio frames: Hann window, OpenCV's DFT, power spectrum,
// triangular mel filter bank (HTK mel scale), log, orthonormal DCT-II.
#include <algorithm>
#include <cmath>
#include <numbers>
#include <vector>

#include "engine/fusion/sound.h"
#include "opencv2/core.hpp"

namespace wentwrong::fusion {
namespace {

double HzToMel(double hz) { return 2595.0 * std::log10(1.0 + hz / 700.0); }
double MelToHz(double mel) {
  return 700.0 * (std::pow(10.0, mel / 2595.0) - 1.0);
}

// The log of energies below this is clamped (silence gives finite MFCCs).
constexpr double kEnergyFloor = 1e-10;
// The level of an all-zero frame, dBFS.
constexpr double kSilenceDbfs = -200.0;

}  // namespace

struct MfccExtractor::Impl {
  int frame = 0;
  int hop = 0;
  int nfft = 0;
  int bands = 0;
  int coefficients = 0;
  std::vector<float> window;  // Hann, `frame` values
  // Mel filter weights over the nfft / 2 + 1 power bins: bands rows.
  cv::Mat filters;  // CV_32F, bands x (nfft / 2 + 1)
  // Orthonormal DCT-II, the first `coefficients` rows.
  cv::Mat dct;  // CV_32F, coefficients x bands
  // Buffers reused by every frame.
  cv::Mat input, spectrum, power, mel, cepstrum;
};

MfccExtractor::MfccExtractor(const SoundOptions& options,
                             uint32_t sample_rate_hz)
    : impl_(std::make_unique<Impl>()) {
  Impl& m = *impl_;
  const double rate = std::max<uint32_t>(sample_rate_hz, 1);
  m.frame =
      std::max(2, static_cast<int>(std::lround(options.frame_seconds * rate)));
  m.hop =
      std::max(1, static_cast<int>(std::lround(options.hop_seconds * rate)));
  m.nfft = 1;
  while (m.nfft < m.frame) m.nfft *= 2;
  m.bands = std::max(1, options.mel_bands);
  m.coefficients = std::clamp(options.coefficients, 1, m.bands);

  m.window.resize(m.frame);
  for (int n = 0; n < m.frame; ++n) {
    m.window[n] = static_cast<float>(
        0.5 - 0.5 * std::cos(2.0 * std::numbers::pi * n / (m.frame - 1)));
  }

  const int bins = m.nfft / 2 + 1;
  const double nyquist = rate / 2.0;
  const double hi = std::min(options.max_hz, nyquist);
  const double lo = std::clamp(options.min_hz, 0.0, hi);
  const double mel_lo = HzToMel(lo), mel_hi = HzToMel(hi);
  std::vector<double> edges(m.bands + 2);
  for (int i = 0; i < m.bands + 2; ++i) {
    edges[i] = MelToHz(mel_lo + (mel_hi - mel_lo) * i / (m.bands + 1));
  }
  m.filters = cv::Mat::zeros(m.bands, bins, CV_32F);
  for (int b = 0; b < m.bands; ++b) {
    const double left = edges[b], centre = edges[b + 1], right = edges[b + 2];
    for (int k = 0; k < bins; ++k) {
      const double f = k * rate / m.nfft;
      double w = 0.0;
      if (f > left && f <= centre && centre > left) {
        w = (f - left) / (centre - left);
      } else if (f > centre && f < right && right > centre) {
        w = (right - f) / (right - centre);
      }
      m.filters.at<float>(b, k) = static_cast<float>(w);
    }
  }

  m.dct = cv::Mat(m.coefficients, m.bands, CV_32F);
  for (int c = 0; c < m.coefficients; ++c) {
    const double scale = std::sqrt((c == 0 ? 1.0 : 2.0) / m.bands);
    for (int n = 0; n < m.bands; ++n) {
      m.dct.at<float>(c, n) = static_cast<float>(
          scale * std::cos(std::numbers::pi * c * (n + 0.5) / m.bands));
    }
  }
  m.input = cv::Mat::zeros(1, m.nfft, CV_32F);
  m.power = cv::Mat(bins, 1, CV_32F);
}

MfccExtractor::~MfccExtractor() = default;

int MfccExtractor::frame_samples() const { return impl_->frame; }
int MfccExtractor::hop_samples() const { return impl_->hop; }

double MfccExtractor::Compute(std::span<const float> frame,
                              std::span<float> mfcc) {
  Impl& m = *impl_;
  const size_t n = std::min<size_t>(frame.size(), m.frame);
  double sum_sq = 0.0;
  float* in = m.input.ptr<float>();
  for (size_t i = 0; i < n; ++i) {
    sum_sq += static_cast<double>(frame[i]) * frame[i];
    in[i] = frame[i] * m.window[i];
  }
  std::fill(in + n, in + m.nfft, 0.0f);
  cv::dft(m.input, m.spectrum, cv::DFT_COMPLEX_OUTPUT);
  const cv::Vec2f* x = m.spectrum.ptr<cv::Vec2f>();
  float* p = m.power.ptr<float>();
  const int bins = m.nfft / 2 + 1;
  const float norm = 1.0f / static_cast<float>(m.nfft);
  for (int k = 0; k < bins; ++k) {
    p[k] = (x[k][0] * x[k][0] + x[k][1] * x[k][1]) * norm;
  }
  m.mel = m.filters * m.power;  // bands x 1
  float* e = m.mel.ptr<float>();
  for (int b = 0; b < m.bands; ++b) {
    e[b] = static_cast<float>(std::log(std::max<double>(e[b], kEnergyFloor)));
  }
  m.cepstrum = m.dct * m.mel;  // coefficients x 1
  const float* c = m.cepstrum.ptr<float>();
  const size_t out = std::min<size_t>(mfcc.size(), m.coefficients);
  std::copy(c, c + out, mfcc.begin());
  if (n == 0 || sum_sq <= 0.0) return kSilenceDbfs;
  const double rms = std::sqrt(sum_sq / static_cast<double>(m.frame));
  return std::max(kSilenceDbfs, 20.0 * std::log10(rms));
}

std::vector<float> FragmentFeatures(
    const std::vector<std::vector<float>>& mfccs,
    const std::vector<double>& levels) {
  if (mfccs.empty()) return {};
  const size_t c = mfccs[0].size();
  std::vector<double> mean(c, 0.0), sq(c, 0.0);
  for (const std::vector<float>& frame : mfccs) {
    for (size_t i = 0; i < c && i < frame.size(); ++i) {
      mean[i] += frame[i];
      sq[i] += static_cast<double>(frame[i]) * frame[i];
    }
  }
  const double count = static_cast<double>(mfccs.size());
  std::vector<float> features(2 * c + 1);
  for (size_t i = 0; i < c; ++i) {
    const double mu = mean[i] / count;
    features[i] = static_cast<float>(mu);
    features[c + i] =
        static_cast<float>(std::sqrt(std::max(0.0, sq[i] / count - mu * mu)));
  }
  double level = 0.0;
  for (const double l : levels) level += l;
  features[2 * c] = static_cast<float>(
      levels.empty() ? kSilenceDbfs
                     : level / static_cast<double>(levels.size()));
  return features;
}

}  // namespace wentwrong::fusion
