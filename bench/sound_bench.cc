// The cost of the sound path: seconds of 16 kHz mono audio that one CPU
// second turns into per-tick sound classes with SoundStream (framing, DFT,
// mel bank, MFCC, fragments) and a trained SVM, pushed in 64 ms chunks and
// classified every 0.1 s, as a session does.
//
//   sound_bench [--seconds N] [--repeats N] [--train-scenes N]
//
// --seconds N       audio per pass (default 60), a scene of ego noise runs,
//                   quiet and impacts
// --repeats N       passes; the median is reported (default 7)
// --train-scenes N  synthesised scenes the classifier is trained on
//                   (default 40, seed 1)
#include <time.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "engine/fusion/sound.h"
#include "sim/audio_synth.h"
#include "sim/random.h"
#include "sim/sound_scenes.h"

namespace wentwrong {
namespace {

double CpuSeconds() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return ts.tv_sec + ts.tv_nsec * 1e-9;
}

struct Flags {
  int seconds = 60;
  int repeats = 7;
  int train_scenes = 40;
};

bool Parse(int argc, char** argv, Flags* f) {
  for (int i = 1; i < argc; ++i) {
    const bool has_value = i + 1 < argc;
    int* target = nullptr;
    if (std::strcmp(argv[i], "--seconds") == 0) target = &f->seconds;
    if (std::strcmp(argv[i], "--repeats") == 0) target = &f->repeats;
    if (std::strcmp(argv[i], "--train-scenes") == 0) {
      target = &f->train_scenes;
    }
    if (target == nullptr || !has_value) return false;
    *target = std::atoi(argv[++i]);
    if (*target < 1) return false;
  }
  return f->train_scenes >= 4;
}

// One pass: the whole audio through a fresh stream. Returns CPU seconds
// and counts the ticks by class.
double Pass(const fusion::SoundClassifier* classifier,
            const std::vector<float>& audio, int counts[4]) {
  constexpr uint32_t kRate = 16000;
  constexpr size_t kChunk = 1024;
  constexpr double kTick = 0.1;
  const double start = CpuSeconds();
  fusion::SoundStream stream(classifier, kRate);
  int ticks_done = 0;
  for (size_t begin = 0; begin < audio.size(); begin += kChunk) {
    const size_t n = std::min(kChunk, audio.size() - begin);
    stream.Push(static_cast<double>(begin) / kRate,
                std::span<const float>(audio.data() + begin, n));
    // A tick is classified once the frames centred in it are complete.
    while ((ticks_done + 1) * kTick + 0.016 <= stream.end_t()) {
      ++counts[stream.Classify(ticks_done * kTick, (ticks_done + 1) * kTick)];
      ++ticks_done;
    }
  }
  return CpuSeconds() - start;
}

int Run(const Flags& f) {
  sim::SoundSceneOptions scenes;
  scenes.scenes = f.train_scenes;
  const fusion::SoundOptions options;
  const auto windows = sim::MakeSoundWindows(scenes, options, 1);
  auto classifier = fusion::SoundClassifier::Train(
      sim::SoundExamples(windows, 0.0, false), options, {});
  if (!classifier.ok()) {
    std::fprintf(stderr, "sound_bench: %s\n",
                 std::string(classifier.status().message()).c_str());
    return 1;
  }

  // The audio: 2 s runs alternating still and moving, an impact a second.
  sim::AudioScene scene;
  const int steps = f.seconds * 10;
  for (int s = 0; s < steps; ++s) {
    scene.ego_effort.push_back((s / 20) % 2 == 0 ? 0.0 : 0.8);
    if (s % 10 == 5) scene.impacts.push_back({s * 0.1 + 0.03, 0.7});
  }
  sim::Rng rng(7);
  const std::vector<int16_t> pcm =
      sim::SynthesizeAudio(scene, sim::AudioSynthOptions(), rng);
  std::vector<float> audio(pcm.size());
  for (size_t i = 0; i < pcm.size(); ++i) audio[i] = pcm[i] / 32768.0f;

  std::vector<double> with_svm, features_only;
  int counts[4] = {0, 0, 0, 0};
  for (int r = 0; r < f.repeats; ++r) {
    int c[4] = {0, 0, 0, 0};
    with_svm.push_back(Pass(classifier->get(), audio, c));
    if (r == 0) std::copy(c, c + 4, counts);
    int ignored[4] = {0, 0, 0, 0};
    features_only.push_back(Pass(nullptr, audio, ignored));
  }
  std::sort(with_svm.begin(), with_svm.end());
  std::sort(features_only.begin(), features_only.end());
  const double svm = with_svm[with_svm.size() / 2];
  const double feat = features_only[features_only.size() / 2];
  std::printf(
      "audio per pass          %d s at 16 kHz, %d ticks (no sound %d, "
      "drop %d, ego noise %d)\n",
      f.seconds, counts[1] + counts[2] + counts[3], counts[1], counts[2],
      counts[3]);
  std::printf(
      "SoundStream + SVM       %.4f CPU s per pass: %.0f s of audio "
      "per CPU s\n",
      svm, f.seconds / svm);
  std::printf(
      "features only (no SVM)  %.4f CPU s per pass: %.0f s of audio "
      "per CPU s\n",
      feat, f.seconds / feat);
  std::printf("one core keeps up with  %.0f streams of 16 kHz audio\n",
              f.seconds / svm);
  return 0;
}

}  // namespace
}  // namespace wentwrong

int main(int argc, char** argv) {
  wentwrong::Flags f;
  if (!wentwrong::Parse(argc, argv, &f)) {
    std::fprintf(stderr,
                 "usage: sound_bench [--seconds N] [--repeats N] "
                 "[--train-scenes N]\n");
    return 2;
  }
  return wentwrong::Run(f);
}
