// The microphone's sound classes, as in the paper: audio cut into frames,
// DFT (OpenCV), mel filter bank and MFCC; the frames of a tick whose energy
// passes a threshold form a fragment, described by its MFCC statistics and
// classified by an SVM (OpenCV ml) as drop or ego noise; a tick without
// such frames is NO_SOUND. docs/sound.md describes each step.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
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

// InvalidArgument naming the field when `options` cannot make features:
// frame and hop lengths must be positive and finite (hop <= frame),
// 1 <= coefficients <= mel_bands <= 128, 0 <= min_hz < max_hz, a finite
// threshold and min_fragment_frames >= 1.
[[nodiscard]] absl::Status ValidateSoundOptions(const SoundOptions& options);

// MFCC of one frame: Hann window, DFT (cv::dft, zero-padded to a power of
// two), power spectrum, triangular filters evenly spaced on the HTK mel
// scale between min_hz and max_hz (clipped to Nyquist), natural log
// (energies floored at 1e-10), DCT-II (orthonormal). `options` should pass
// ValidateSoundOptions; out-of-range values are clamped. Not thread-safe
// (keeps buffers); cheap to make.
class MfccExtractor {
 public:
  MfccExtractor(const SoundOptions& options, uint32_t sample_rate_hz);
  ~MfccExtractor();
  int frame_samples() const;
  int hop_samples() const;
  // `frame` has frame_samples() values in [-1, 1] (fewer are padded with
  // zeros); writes options.coefficients values to `mfcc` (or as many as it
  // holds) and returns the frame's RMS level in dBFS (-200 for silence).
  double Compute(std::span<const float> frame, std::span<float> mfcc);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// One fragment's description: the mean and standard deviation of each MFCC
// over its frames, and its mean level (dBFS): 2 * coefficients + 1 values
// (means first, then deviations, then the level). Empty for no frames.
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
// once shared (set_metric is for the trainer, before), so one classifier
// serves every session's thread.
class SoundClassifier {
 public:
  // InvalidArgument for no examples, a label other than DROP or EGO_NOISE,
  // a single class, features of differing lengths or not finite, or
  // options that fail ValidateSoundOptions. Features are standardised with
  // the examples' mean and deviation (floored at 1e-6) before the SVM.
  [[nodiscard]] static absl::StatusOr<std::unique_ptr<SoundClassifier>> Train(
      const std::vector<SoundExample>& examples, const SoundOptions& options,
      const SoundTrainOptions& train_options);
  // From a bundle of engine kSoundBundleEngine; InvalidArgument naming the
  // field that is missing or wrong (options out of range, mean or scale of
  // the wrong length or not finite, an SVM blob that does not parse or does
  // not fit the features).
  [[nodiscard]] static absl::StatusOr<std::unique_ptr<SoundClassifier>>
  FromBundle(const v1::ModelBundle& bundle);
  ~SoundClassifier();

  // The bundle: engine kSoundBundleEngine, blobs["svm"] the SVM written by
  // cv::FileStorage (YAML), parameters "feature_mean" and "feature_scale",
  // the SoundOptions as hyperparameters, provenance.metrics as given to
  // set_metric. classes and schema are left empty: a model set's bundles
  // share them, so the caller copies the set's in before writing.
  v1::ModelBundle ToBundle() const;
  // Training figures kept for ToBundle's provenance (e.g. "accuracy").
  void set_metric(const std::string& name, double value);
  const SoundOptions& options() const;
  // DROP or EGO_NOISE for a fragment's features. Thread-safe.
  v1::SoundClass Classify(std::span<const float> features) const;

 private:
  struct Impl;
  explicit SoundClassifier(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

struct SoundStreamOptions {
  // Loud frames kept at most, seconds of audio (default 10 s): older ones
  // are forgotten even if no Classify asked for them.
  double max_buffer_seconds = 10.0;
};

// One session's audio: mono samples in, a sound class per tick out. Frames
// start every hop from the first sample pushed; each frame's MFCC and level
// is computed once, and only frames whose level passes the energy
// threshold are kept (silent frames can never join a fragment). Not
// thread-safe.
class SoundStream {
 public:
  // `classifier` may be null (every tick NO_SOUND, default SoundOptions);
  // it must outlive this. The features follow the classifier's options.
  SoundStream(const SoundClassifier* classifier, uint32_t sample_rate_hz,
              const SoundStreamOptions& stream_options = {});
  // Features only (Classify gives NO_SOUND): frames and fragments as a
  // classifier with `options` would see them, for making training data.
  SoundStream(const SoundOptions& options, uint32_t sample_rate_hz,
              const SoundStreamOptions& stream_options = {});
  ~SoundStream();
  // Appends samples in [-1, 1] that start at robot time `t` (s). A gap
  // since the previous samples is silence (frames wholly inside it are
  // skipped, so a long gap costs nothing); the caller has refused
  // overlaps: samples that start earlier than end_t() are taken as
  // continuing at end_t(). Non-finite t is ignored.
  void Push(double t, std::span<const float> samples);
  // The features of the fragment in [from_t, to_t): the kept frames
  // centred in it, if there are at least min_fragment_frames of them.
  // Frames centred before from_t are then forgotten: calls come with
  // increasing windows.
  std::optional<std::vector<float>> Fragment(double from_t, double to_t);
  // The class of the frames centred in [from_t, to_t): NO_SOUND without a
  // fragment (or without a classifier), else the classifier's verdict for
  // it. Forgets like Fragment.
  v1::SoundClass Classify(double from_t, double to_t);
  // Time just after the last sample pushed (0 before any).
  double end_t() const;
  // Loud frames currently kept (for tests of the memory bound).
  size_t kept_frames() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace wentwrong::fusion
