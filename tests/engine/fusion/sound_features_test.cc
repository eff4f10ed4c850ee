#include <cmath>
#include <numbers>
#include <vector>

#include "engine/fusion/sound.h"
#include "gtest/gtest.h"
#include "opencv2/core.hpp"

namespace wentwrong::fusion {
namespace {

constexpr uint32_t kRate = 16000;

std::vector<float> Tone(double hz, double amplitude, int n, uint32_t rate) {
  std::vector<float> x(n);
  for (int i = 0; i < n; ++i) {
    x[i] = static_cast<float>(amplitude *
                              std::sin(2.0 * std::numbers::pi * hz * i / rate));
  }
  return x;
}

double HzToMel(double hz) { return 2595.0 * std::log10(1.0 + hz / 700.0); }
double MelToHz(double mel) {
  return 700.0 * (std::pow(10.0, mel / 2595.0) - 1.0);
}

// Centre frequency of mel band b, as the documented filter bank spaces them.
double BandCentreHz(const SoundOptions& o, uint32_t rate, int b) {
  const double lo = HzToMel(o.min_hz);
  const double hi = HzToMel(std::min(o.max_hz, rate / 2.0));
  return MelToHz(lo + (hi - lo) * (b + 1) / (o.mel_bands + 1));
}

// With every coefficient kept the DCT-II is invertible: OpenCV's inverse
// DCT (orthonormal) gives back the log mel energies.
std::vector<float> LogMel(const std::vector<float>& mfcc) {
  cv::Mat c(1, static_cast<int>(mfcc.size()), CV_32F);
  for (size_t i = 0; i < mfcc.size(); ++i) c.at<float>(0, i) = mfcc[i];
  cv::Mat e;
  cv::dct(c, e, cv::DCT_INVERSE);
  return std::vector<float>(e.begin<float>(), e.end<float>());
}

TEST(MfccExtractorTest, FrameAndHopFollowTheSampleRate) {
  const SoundOptions o;
  MfccExtractor a(o, 16000);
  EXPECT_EQ(a.frame_samples(), 512);
  EXPECT_EQ(a.hop_samples(), 256);
  MfccExtractor b(o, 8000);
  EXPECT_EQ(b.frame_samples(), 256);
  EXPECT_EQ(b.hop_samples(), 128);
}

TEST(MfccExtractorTest, PureToneLandsInItsMelBand) {
  SoundOptions o;
  o.coefficients = o.mel_bands;
  MfccExtractor mfcc(o, kRate);
  for (int band : {3, 10, 17, 22}) {
    const double hz = BandCentreHz(o, kRate, band);
    const std::vector<float> frame = Tone(hz, 0.5, mfcc.frame_samples(), kRate);
    std::vector<float> c(o.coefficients);
    mfcc.Compute(frame, c);
    const std::vector<float> e = LogMel(c);
    const int loudest =
        static_cast<int>(std::max_element(e.begin(), e.end()) - e.begin());
    EXPECT_EQ(loudest, band) << hz << " Hz";
    // Far bands hold almost nothing (the Hann window's leakage only).
    EXPECT_LT(e[(band + 12) % o.mel_bands], e[band] - 6.0) << hz << " Hz";
  }
}

TEST(MfccExtractorTest, SilenceGivesTheOrthonormalDctOfTheFloor) {
  // Every log energy is log(1e-10): c0 = sqrt(B) * log(1e-10), the rest 0.
  const SoundOptions o;
  MfccExtractor mfcc(o, kRate);
  std::vector<float> frame(mfcc.frame_samples(), 0.0f);
  std::vector<float> c(o.coefficients, 1.0f);
  EXPECT_EQ(mfcc.Compute(frame, c), -200.0);
  EXPECT_NEAR(c[0], std::sqrt(26.0) * std::log(1e-10), 1e-3);
  for (int i = 1; i < o.coefficients; ++i) EXPECT_NEAR(c[i], 0.0, 1e-3);
}

TEST(MfccExtractorTest, DctKeepsTheEnergyOfTheLogMelEnergies) {
  // Orthonormal: the sum of squares is the same on both sides.
  SoundOptions o;
  o.coefficients = o.mel_bands;
  MfccExtractor mfcc(o, kRate);
  std::vector<float> frame = Tone(440.0, 0.3, mfcc.frame_samples(), kRate);
  const std::vector<float> other =
      Tone(2500.0, 0.1, mfcc.frame_samples(), kRate);
  for (size_t i = 0; i < frame.size(); ++i) frame[i] += other[i];
  std::vector<float> c(o.coefficients);
  mfcc.Compute(frame, c);
  const std::vector<float> e = LogMel(c);
  double sc = 0.0, se = 0.0;
  for (int i = 0; i < o.mel_bands; ++i) {
    sc += c[i] * c[i];
    se += e[i] * e[i];
  }
  EXPECT_NEAR(sc, se, 1e-3 * se);
  // And the first coefficients alone match the full set's.
  SoundOptions few;
  MfccExtractor mfcc13(few, kRate);
  std::vector<float> c13(few.coefficients);
  mfcc13.Compute(frame, c13);
  for (int i = 0; i < few.coefficients; ++i) EXPECT_NEAR(c13[i], c[i], 1e-3);
}

TEST(MfccExtractorTest, LevelIsTheFramesRmsInDbfs) {
  const SoundOptions o;
  MfccExtractor mfcc(o, kRate);
  std::vector<float> c(o.coefficients);
  // A full-scale sine: RMS 1/sqrt(2), -3.01 dBFS; a tenth of it, -23.01.
  EXPECT_NEAR(mfcc.Compute(Tone(1000.0, 1.0, 512, kRate), c), -3.01, 0.05);
  EXPECT_NEAR(mfcc.Compute(Tone(1000.0, 0.1, 512, kRate), c), -23.01, 0.05);
  // A short frame is padded with zeros.
  EXPECT_LT(mfcc.Compute(Tone(1000.0, 1.0, 128, kRate), c), -8.0);
}

TEST(MfccExtractorTest, LowSampleRateClipsTheBankAtNyquist) {
  const SoundOptions o;  // max_hz 8000 > 4000 Nyquist
  MfccExtractor mfcc(o, 8000);
  std::vector<float> c(o.coefficients);
  mfcc.Compute(Tone(3000.0, 0.5, mfcc.frame_samples(), 8000), c);
  for (const float v : c) EXPECT_TRUE(std::isfinite(v));
}

TEST(FragmentFeaturesTest, MeansDeviationsAndLevel) {
  const std::vector<std::vector<float>> mfccs = {
      {1, 10, 0}, {3, 10, 0}, {5, 10, 0}, {7, 10, 0}};
  const std::vector<double> levels = {-10, -20, -30, -40};
  const std::vector<float> f = FragmentFeatures(mfccs, levels);
  ASSERT_EQ(f.size(), 7u);
  EXPECT_FLOAT_EQ(f[0], 4.0f);
  EXPECT_FLOAT_EQ(f[1], 10.0f);
  EXPECT_FLOAT_EQ(f[2], 0.0f);
  EXPECT_NEAR(f[3], std::sqrt(5.0), 1e-5);  // population deviation
  EXPECT_NEAR(f[4], 0.0, 1e-5);
  EXPECT_NEAR(f[5], 0.0, 1e-5);
  EXPECT_FLOAT_EQ(f[6], -25.0f);
  EXPECT_TRUE(FragmentFeatures({}, {}).empty());
}

TEST(FragmentFeaturesTest, DefaultOptionsGive27Values) {
  const SoundOptions o;
  MfccExtractor mfcc(o, kRate);
  std::vector<std::vector<float>> mfccs(3, std::vector<float>(o.coefficients));
  std::vector<double> levels;
  for (auto& c : mfccs) {
    levels.push_back(mfcc.Compute(Tone(700.0, 0.2, 512, kRate), c));
  }
  EXPECT_EQ(FragmentFeatures(mfccs, levels).size(), 27u);
}

TEST(ValidateSoundOptionsTest, NamesTheField) {
  EXPECT_TRUE(ValidateSoundOptions(SoundOptions()).ok());
  auto message = [](SoundOptions o) {
    return std::string(ValidateSoundOptions(o).message());
  };
  SoundOptions o;
  o.frame_seconds = 0;
  EXPECT_NE(message(o).find("frame_seconds"), std::string::npos);
  o = SoundOptions();
  o.hop_seconds = 0.05;
  EXPECT_NE(message(o).find("hop_seconds"), std::string::npos);
  o = SoundOptions();
  o.coefficients = 27;
  EXPECT_NE(message(o).find("coefficients"), std::string::npos);
  o = SoundOptions();
  o.mel_bands = 0;
  EXPECT_NE(message(o).find("mel_bands"), std::string::npos);
  o = SoundOptions();
  o.min_hz = 9000;
  EXPECT_NE(message(o).find("min_hz"), std::string::npos);
  o = SoundOptions();
  o.energy_threshold_dbfs = NAN;
  EXPECT_NE(message(o).find("energy_threshold_dbfs"), std::string::npos);
  o = SoundOptions();
  o.min_fragment_frames = 0;
  EXPECT_NE(message(o).find("min_fragment_frames"), std::string::npos);
}

}  // namespace
}  // namespace wentwrong::fusion
