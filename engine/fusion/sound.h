// The microphone's sound classes, as in the paper: audio cut into frames,
// DFT (OpenCV), mel filter bank and MFCC; the frames of a tick whose energy
// passes a threshold form a fragment, described by its MFCC statistics and
// classified by an SVM (OpenCV ml) as drop or ego noise; a tick without
// such frames is NO_SOUND. docs/fusion.md describes each step.
#pragma once

#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "wentwrong/v1/model.pb.h"
#include "wentwrong/v1/observation.pb.h"

namespace wentwrong::fusion {

// The model set file of the sound classifier: models/<set>/<version>/
// sound.pb, a ModelBundle with this engine name.
inline constexpr char kSoundBundleEngine[] = "sound";

// Every field has the documented default; frames are in seconds so that
// any sample rate gives the same features.
struct SoundOptions {
  double frame_seconds = 0.032;  // 512 samples at 16 kHz
  double hop_seconds = 0.016;
  int mel_bands = 26;
  int coefficients = 13;  // MFCCs kept, c0 included
  double min_hz = 50.0;
  double max_hz = 8000.0;  // clipped to the Nyquist frequency
  // A frame belongs to a fragment when its RMS level is at least this,
  // dB relative to full scale.
  double energy_threshold_dbfs = -45.0;
  // A tick needs at least this many such frames to have a fragment.
  int min_fragment_frames = 2;
};

// MFCC of one frame: the log mel energies' DCT-II (orthonormal). Not
// thread-safe (keeps buffers); cheap to make.
class MfccExtractor {
 public:
  MfccExtractor(const SoundOptions& options, uint32_t sample_rate_hz);
  ~MfccExtractor();
  int frame_samples() const;
  int hop_samples() const;
  // `frame` has frame_samples() values in [-1, 1]; writes
  // options.coefficients values to `mfcc` and returns the frame's RMS level
  // in dBFS.
  double Compute(std::span<const float> frame, std::span<float> mfcc);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// One fragment's description: the mean and standard deviation of each MFCC
// over its frames, and its mean level (dBFS): 2 * coefficients + 1 values.
std::vector<float> FragmentFeatures(
    const std::vector<std::vector<float>>& mfccs,
    const std::vector<double>& levels);

// A labelled fragment for training.
struct SoundExample {
  std::vector<float> features;                         // FragmentFeatures
  v1::SoundClass label = v1::SOUND_CLASS_UNSPECIFIED;  // DROP or EGO_NOISE
};

struct SoundTrainOptions {
  // OpenCV's RBF SVM, C and gamma chosen by its trainAuto over this many
  // folds.
  int folds = 5;
  uint64_t seed = 1;
};

// The trained SVM with the feature scaling it was fitted with. Immutable
// after construction, so one classifier serves every session's thread.
class SoundClassifier {
 public:
  // InvalidArgument for no examples, a single class, or features of
  // differing lengths.
  [[nodiscard]] static absl::StatusOr<std::unique_ptr<SoundClassifier>> Train(
      const std::vector<SoundExample>& examples, const SoundOptions& options,
      const SoundTrainOptions& train_options);
  // From a bundle of engine kSoundBundleEngine; InvalidArgument naming what
  // is wrong with it.
  [[nodiscard]] static absl::StatusOr<std::unique_ptr<SoundClassifier>>
  FromBundle(const v1::ModelBundle& bundle);
  ~SoundClassifier();

  v1::ModelBundle ToBundle() const;
  const SoundOptions& options() const;
  // DROP or EGO_NOISE for a fragment's features. Thread-safe.
  v1::SoundClass Classify(std::span<const float> features) const;

 private:
  struct Impl;
  explicit SoundClassifier(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

// One session's audio: mono samples in, a sound class per tick out. Not
// thread-safe.
class SoundStream {
 public:
  // `classifier` may be null (every tick NO_SOUND); it must outlive this.
  SoundStream(const SoundClassifier* classifier, uint32_t sample_rate_hz);
  ~SoundStream();
  // Appends samples in [-1, 1] that start at robot time `t` (s). A gap
  // since the previous samples is filled with silence; the caller has
  // refused overlaps.
  void Push(double t, std::span<const float> samples);
  // The class of the frames centred in [from_t, to_t): NO_SOUND without a
  // fragment, else the classifier's verdict for it. Frames before from_t
  // may then be forgotten: calls come with increasing windows.
  v1::SoundClass Classify(double from_t, double to_t);
  // Time just after the last sample pushed.
  double end_t() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace wentwrong::fusion
