// A session's audio cut into frames at the hop; the loud frames' MFCC and
// level are kept until the tick windows that hold them are classified.
#include <algorithm>
#include <cmath>
#include <deque>
#include <utility>

#include "engine/fusion/sound.h"

namespace wentwrong::fusion {
namespace {

struct Frame {
  double centre_t = 0.0;
  double level_dbfs = 0.0;
  std::vector<float> mfcc;
};

}  // namespace

struct SoundStream::Impl {
  Impl(const SoundClassifier* c, const SoundOptions& o, uint32_t rate,
       const SoundStreamOptions& so)
      : classifier(c),
        options(o),
        sample_rate(std::max<uint32_t>(rate, 1)),
        mfcc(options, sample_rate),
        frame(mfcc.frame_samples()),
        hop(mfcc.hop_samples()) {
    const double frames_per_second = sample_rate / static_cast<double>(hop);
    max_frames = static_cast<size_t>(std::max(
        1.0, std::min(1e7, so.max_buffer_seconds * frames_per_second)));
  }

  // Frames every hop from sample 0 that are wholly in the pending samples.
  void ProcessFrames() {
    size_t head = 0;
    while (pending.size() - head >= static_cast<size_t>(frame)) {
      const double level = mfcc.Compute(
          std::span<const float>(pending.data() + head, frame), coefficients);
      if (level >= options.energy_threshold_dbfs) {
        Frame f;
        f.centre_t = t0 + (pending_start + frame / 2.0) / sample_rate;
        f.level_dbfs = level;
        f.mfcc = coefficients;
        frames.push_back(std::move(f));
        if (frames.size() > max_frames) frames.pop_front();
      }
      head += hop;
      pending_start += hop;
    }
    pending.erase(pending.begin(), pending.begin() + head);
  }

  const SoundClassifier* classifier;
  const SoundOptions options;
  const uint32_t sample_rate;
  MfccExtractor mfcc;
  const int frame;
  const int hop;
  size_t max_frames = 0;

  bool started = false;
  double t0 = 0.0;            // robot time of sample 0
  int64_t end_index = 0;      // index just after the last sample pushed
  int64_t pending_start = 0;  // index of pending[0]; a multiple of hop
  std::vector<float> pending;
  std::vector<float> coefficients = std::vector<float>(options.coefficients);
  std::deque<Frame> frames;  // loud frames, by time
};

SoundStream::SoundStream(const SoundClassifier* classifier,
                         uint32_t sample_rate_hz,
                         const SoundStreamOptions& stream_options)
    : impl_(std::make_unique<Impl>(
          classifier,
          classifier != nullptr ? classifier->options() : SoundOptions(),
          sample_rate_hz, stream_options)) {}

SoundStream::SoundStream(const SoundOptions& options, uint32_t sample_rate_hz,
                         const SoundStreamOptions& stream_options)
    : impl_(std::make_unique<Impl>(nullptr, options, sample_rate_hz,
                                   stream_options)) {}

SoundStream::~SoundStream() = default;

void SoundStream::Push(double t, std::span<const float> samples) {
  Impl& m = *impl_;
  if (!std::isfinite(t)) return;
  if (!m.started) {
    m.started = true;
    m.t0 = t;
  }
  const double offset = std::round((t - m.t0) * m.sample_rate);
  int64_t start = m.end_index;
  if (offset > static_cast<double>(m.end_index)) {
    // Beyond 2^62 samples the clock is broken; treat it as contiguous.
    start = offset < 4e18 ? static_cast<int64_t>(offset) : m.end_index;
  }
  if (start > m.end_index) {
    const int64_t gap = start - m.end_index;
    if (gap <= m.frame) {
      m.pending.insert(m.pending.end(), static_cast<size_t>(gap), 0.0f);
    } else {
      // Finish the frames that overlap the samples before the gap, then
      // skip to the first frame that reaches into the new samples: the
      // frames between are all silence and would not be kept.
      m.pending.insert(m.pending.end(), static_cast<size_t>(m.frame), 0.0f);
      m.ProcessFrames();
      const int64_t first = (start - m.frame) / m.hop + 1;
      const int64_t next = std::max(m.pending_start, first * m.hop);
      m.pending.clear();
      m.pending.insert(m.pending.end(), static_cast<size_t>(start - next),
                       0.0f);
      m.pending_start = next;
    }
  }
  m.pending.insert(m.pending.end(), samples.begin(), samples.end());
  m.end_index = start + static_cast<int64_t>(samples.size());
  m.ProcessFrames();
}

std::optional<std::vector<float>> SoundStream::Fragment(double from_t,
                                                        double to_t) {
  Impl& m = *impl_;
  while (!m.frames.empty() && m.frames.front().centre_t < from_t) {
    m.frames.pop_front();
  }
  std::vector<std::vector<float>> mfccs;
  std::vector<double> levels;
  for (const Frame& f : m.frames) {
    if (f.centre_t >= to_t) break;
    mfccs.push_back(f.mfcc);
    levels.push_back(f.level_dbfs);
  }
  if (mfccs.empty() ||
      mfccs.size() < static_cast<size_t>(m.options.min_fragment_frames)) {
    return std::nullopt;
  }
  return FragmentFeatures(mfccs, levels);
}

v1::SoundClass SoundStream::Classify(double from_t, double to_t) {
  std::optional<std::vector<float>> features = Fragment(from_t, to_t);
  if (!features.has_value() || impl_->classifier == nullptr) {
    return v1::SOUND_CLASS_NO_SOUND;
  }
  return impl_->classifier->Classify(*features);
}

double SoundStream::end_t() const {
  const Impl& m = *impl_;
  if (!m.started) return 0.0;
  return m.t0 + static_cast<double>(m.end_index) / m.sample_rate;
}

size_t SoundStream::kept_frames() const { return impl_->frames.size(); }

}  // namespace wentwrong::fusion
