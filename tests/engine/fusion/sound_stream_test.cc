#include <cmath>
#include <numbers>
#include <vector>

#include "engine/fusion/sound.h"
#include "gtest/gtest.h"

namespace wentwrong::fusion {
namespace {

constexpr uint32_t kRate = 16000;

// `seconds` of audio: a 600 Hz tone of amplitude 0.3 where `loud`, else
// quiet noise-free silence.
std::vector<float> Audio(double seconds, double loud_from, double loud_to) {
  const int n = static_cast<int>(std::lround(seconds * kRate));
  std::vector<float> x(n, 0.0f);
  for (int i = 0; i < n; ++i) {
    const double t = static_cast<double>(i) / kRate;
    if (t >= loud_from && t < loud_to) {
      x[i] = static_cast<float>(0.3 *
                                std::sin(2.0 * std::numbers::pi * 600.0 * t));
    }
  }
  return x;
}

void PushInChunks(SoundStream& s, double t0, const std::vector<float>& x,
                  size_t chunk) {
  for (size_t begin = 0; begin < x.size(); begin += chunk) {
    const size_t end = std::min(x.size(), begin + chunk);
    s.Push(t0 + static_cast<double>(begin) / kRate,
           std::span<const float>(x.data() + begin, end - begin));
  }
}

TEST(SoundStreamTest, OnlyTheLoudWindowHasAFragment) {
  SoundStream s(SoundOptions(), kRate);
  PushInChunks(s, 0.0, Audio(1.0, 0.3, 0.4), 1000);
  EXPECT_NEAR(s.end_t(), 1.0, 1e-9);
  for (int w = 0; w < 9; ++w) {
    const auto f = s.Fragment(w * 0.1, (w + 1) * 0.1);
    // The frames straddling 0.3 and 0.4 are single loud frames in windows
    // 2 and 4, below min_fragment_frames.
    EXPECT_EQ(f.has_value(), w == 3) << "window " << w;
    if (f.has_value()) {
      EXPECT_EQ(f->size(), 27u);
    }
  }
}

TEST(SoundStreamTest, FeaturesDoNotDependOnChunking) {
  SoundStream a(SoundOptions(), kRate), b(SoundOptions(), kRate);
  const std::vector<float> x = Audio(0.5, 0.1, 0.4);
  PushInChunks(a, 2.0, x, 1024);
  PushInChunks(b, 2.0, x, 77);
  const auto fa = a.Fragment(2.1, 2.3), fb = b.Fragment(2.1, 2.3);
  ASSERT_TRUE(fa.has_value());
  ASSERT_TRUE(fb.has_value());
  EXPECT_EQ(*fa, *fb);
}

TEST(SoundStreamTest, WithoutAClassifierEveryTickIsNoSound) {
  SoundStream s(nullptr, kRate);
  EXPECT_EQ(s.end_t(), 0.0);
  PushInChunks(s, 0.0, Audio(0.5, 0.0, 0.5), 512);
  EXPECT_EQ(s.Classify(0.1, 0.2), v1::SOUND_CLASS_NO_SOUND);
}

TEST(SoundStreamTest, AGapIsSilenceAndKeepsTheClock) {
  SoundStream s(SoundOptions(), kRate);
  PushInChunks(s, 10.0, Audio(0.2, 0.0, 0.2), 800);
  // A short gap (half a frame) and a long one (an hour).
  PushInChunks(s, 10.21, Audio(0.2, 0.0, 0.2), 800);
  EXPECT_NEAR(s.end_t(), 10.41, 1e-6);
  PushInChunks(s, 3610.0, Audio(0.3, 0.1, 0.2), 800);
  EXPECT_NEAR(s.end_t(), 3610.3, 1e-6);
  EXPECT_TRUE(s.Fragment(10.0, 10.1).has_value());
  EXPECT_TRUE(s.Fragment(10.25, 10.35).has_value());
  EXPECT_FALSE(s.Fragment(10.5, 3610.0).has_value());
  EXPECT_FALSE(s.Fragment(3610.0, 3610.09).has_value());
  EXPECT_TRUE(s.Fragment(3610.1, 3610.2).has_value());
  EXPECT_FALSE(s.Fragment(3610.2, 3610.3).has_value());
}

TEST(SoundStreamTest, OverlapsContinueAtTheEnd) {
  SoundStream s(SoundOptions(), kRate);
  PushInChunks(s, 0.0, Audio(0.2, 0.0, 0.2), 1600);
  s.Push(0.1, Audio(0.1, 0.0, 0.1));  // starts before end_t
  EXPECT_NEAR(s.end_t(), 0.3, 1e-9);
  s.Push(NAN, Audio(0.1, 0.0, 0.1));  // ignored
  EXPECT_NEAR(s.end_t(), 0.3, 1e-9);
}

TEST(SoundStreamTest, MemoryIsBoundedWithoutClassify) {
  SoundStreamOptions bounded;
  bounded.max_buffer_seconds = 2.0;
  SoundStream s(SoundOptions(), kRate, bounded);
  PushInChunks(s, 0.0, Audio(20.0, 0.0, 20.0), 1024);
  // 62.5 frames a second.
  EXPECT_LE(s.kept_frames(), 125u);
  EXPECT_GE(s.kept_frames(), 120u);
  EXPECT_TRUE(s.Fragment(19.8, 19.9).has_value());
  // Forgotten before the window asked for.
  EXPECT_LE(s.kept_frames(), 13u);
}

TEST(SoundStreamTest, ClassifyForgetsEarlierFrames) {
  SoundStream s(SoundOptions(), kRate);
  PushInChunks(s, 0.0, Audio(1.0, 0.0, 1.0), 1024);
  const size_t all = s.kept_frames();
  EXPECT_TRUE(s.Fragment(0.5, 0.6).has_value());
  EXPECT_LT(s.kept_frames(), all / 2 + 2);
  // A window already passed is empty.
  EXPECT_FALSE(s.Fragment(0.0, 0.1).has_value());
}

}  // namespace
}  // namespace wentwrong::fusion
