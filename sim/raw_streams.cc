// MakeRawStreams: the raw sensor samples of an episode from its per-step
// truth, with draws of their own.
#include "sim/raw_streams.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <string>

namespace wentwrong::sim {
namespace {

// Each kind of draw has a stream of its own, so that, e.g., a change to
// the audio leaves the readings as they were.
enum Stream : uint64_t { kReadings = 0, kVision = 1, kAudio = 2 };

void SetVec(Vec3d v, v1::Vec3* out) {
  out->set_x(v.x);
  out->set_y(v.y);
  out->set_z(v.z);
}

// The step values linearly interpolated at time t (held before the first
// and after the last step).
class Interpolator {
 public:
  Interpolator(const std::vector<RawStepTruth>& steps, double step_seconds)
      : steps_(steps), step_seconds_(step_seconds) {}

  // (lower step, weight of the upper one) at time t.
  std::pair<size_t, double> Locate(double t) const {
    const double u = std::max(0.0, t / step_seconds_);
    const size_t k = static_cast<size_t>(u);
    if (k + 1 >= steps_.size()) return {steps_.size() - 1, 0.0};
    return {k, u - static_cast<double>(k)};
  }
  template <typename Get>
  double At(double t, Get get) const {
    const auto [k, w] = Locate(t);
    const double a = get(steps_[k]);
    return w == 0.0 ? a : a + w * (get(steps_[k + 1]) - a);
  }

 private:
  const std::vector<RawStepTruth>& steps_;
  const double step_seconds_;
};

// Times offset + j / hz inside [0, end).
std::vector<double> ReadingTimes(double hz, double offset, double end) {
  std::vector<double> times;
  if (!(hz > 0.0)) return times;
  for (size_t j = 0;; ++j) {
    const double t = offset + static_cast<double>(j) / hz;
    if (!(t < end)) break;
    if (t >= 0.0) times.push_back(t);
  }
  return times;
}

void AddGripper(const std::vector<RawStepTruth>& steps,
                const RawStreamOptions& o, double end, Rng& rng,
                std::vector<v1::RawSample>& out) {
  const Interpolator at(steps, o.step_seconds);
  for (const double t : ReadingTimes(o.gripper_hz, o.gripper_offset_s, end)) {
    v1::RawSample& s = out.emplace_back();
    s.set_t(t);
    v1::GripperReading* g = s.mutable_gripper();
    const double finger =
        at.At(t, [](const RawStepTruth& r) { return r.finger; });
    g->set_finger_position(
        std::clamp(finger + rng.Normal(0.0, o.finger_noise), 0.0, 100.0));
    const double force =
        at.At(t, [](const RawStepTruth& r) { return r.force_n; });
    g->set_force_n(force > 0.0
                       ? std::max(0.0, force + rng.Normal(0.0, o.force_noise_n))
                       : std::abs(rng.Normal(0.0, o.idle_force_noise_n)));
    const double sigma = o.gripper_position_noise_m;
    const Vec3d p{at.At(t, [](const RawStepTruth& r) { return r.gripper.x; }),
                  at.At(t, [](const RawStepTruth& r) { return r.gripper.y; }),
                  at.At(t, [](const RawStepTruth& r) { return r.gripper.z; })};
    SetVec(p + Vec3d{rng.Normal(0.0, sigma), rng.Normal(0.0, sigma),
                     rng.Normal(0.0, sigma)},
           g->mutable_position());
  }
}

void AddLaser(const std::vector<RawStepTruth>& steps, const RawStreamOptions& o,
              double end, Rng& rng, std::vector<v1::RawSample>& out) {
  const Interpolator at(steps, o.step_seconds);
  for (const double t : ReadingTimes(o.laser_hz, o.laser_offset_s, end)) {
    double d = at.At(t, [](const RawStepTruth& r) { return r.laser_m; }) +
               rng.Normal(0.0, o.laser_noise_m);
    if (rng.Bernoulli(o.laser_dropout_prob)) d = o.laser_max_m;
    v1::RawSample& s = out.emplace_back();
    s.set_t(t);
    s.mutable_laser()->set_distance_m(std::clamp(d, 0.0, o.laser_max_m));
  }
}

// Unknown segments of depth segmentation in the clutter around `centre`.
void AddSegments(Vec3d centre, const RawStreamOptions& o, Rng& rng,
                 v1::ObjectDetections* frame) {
  if (o.max_clutter_segments < 1 || !rng.Bernoulli(o.clutter_segment_prob)) {
    return;
  }
  const int n = rng.UniformInt(1, o.max_clutter_segments);
  for (int i = 0; i < n; ++i) {
    const Vec3d size{rng.Uniform(o.segment_min_size_m, o.segment_max_size_m),
                     rng.Uniform(o.segment_min_size_m, o.segment_max_size_m),
                     rng.Uniform(o.segment_min_size_m, o.segment_max_size_m)};
    const double r = o.segment_radius_m * std::sqrt(rng.Uniform());
    const double a = rng.Uniform(0.0, 2.0 * std::numbers::pi);
    v1::ObjectDetection* d = frame->add_detections();
    d->set_source(v1::ObjectDetection::SOURCE_SEGMENT);
    SetVec(
        {centre.x + r * std::cos(a), centre.y + r * std::sin(a), size.z / 2.0},
        d->mutable_position());
    SetVec(size, d->mutable_size());
    d->set_confidence(
        rng.Uniform(o.segment_min_confidence, o.segment_max_confidence));
  }
}

void AddFrames(const std::vector<RawStepTruth>& steps,
               const RawStreamOptions& o, Rng& rng,
               std::vector<v1::RawSample>& out) {
  for (size_t k = 0; k < steps.size(); ++k) {
    const RawStepTruth& r = steps[k];
    const double lead = rng.Uniform(o.camera_min_lead_s, o.camera_max_lead_s);
    v1::RawSample& s = out.emplace_back();
    s.set_t(std::max(0.0, static_cast<double>(k) * o.step_seconds - lead));
    v1::ObjectDetections* frame = s.mutable_objects();
    *frame = r.detections;
    v1::Vec3* camera = frame->mutable_camera_position();
    camera->set_x(camera->x() + rng.Normal(0.0, o.camera_jitter_m));
    camera->set_y(camera->y() + rng.Normal(0.0, o.camera_jitter_m));
    camera->set_z(camera->z() + rng.Normal(0.0, o.camera_jitter_m));
    for (v1::ObjectDetection& d : *frame->mutable_detections()) {
      d.set_confidence(std::clamp(
          o.detection_confidence + rng.Uniform(-o.detection_confidence_spread,
                                               o.detection_confidence_spread),
          0.0, 1.0));
    }
    if (r.clutter) AddSegments(r.clutter_center, o, rng, frame);
  }
}

// The sound scene on a half-step grid, so that step k's ego noise fills
// [t_k - step/2, t_k + step/2), the window of the fused tick k.
AudioScene Scene(const std::vector<RawStepTruth>& steps,
                 const RawStreamOptions& o, Rng& rng) {
  AudioScene scene;
  scene.step_seconds = o.step_seconds / 2.0;
  const size_t n = steps.size();
  for (size_t h = 0; h < 2 * n; ++h) {
    scene.ego_effort.push_back(steps[std::min(n - 1, (h + 1) / 2)].ego_effort);
  }
  const double duration = static_cast<double>(n) * o.step_seconds;
  for (size_t k = 0; k < n; ++k) {
    for (int i = 0; i < steps[k].drop_impacts; ++i) {
      const double t =
          static_cast<double>(k) * o.step_seconds +
          rng.Uniform(o.impact_min_offset_s, o.impact_max_offset_s);
      scene.impacts.push_back(
          {std::clamp(t, 0.0, std::nextafter(duration, 0.0)),
           rng.Uniform(o.impact_min_strength, 1.0)});
    }
  }
  return scene;
}

void AddAudio(const std::vector<RawStepTruth>& steps, const RawStreamOptions& o,
              Rng& rng, std::vector<v1::RawSample>& out) {
  const AudioScene scene = Scene(steps, o, rng);
  const std::vector<int16_t> pcm = SynthesizeAudio(scene, o.audio, rng);
  const size_t chunk = std::max<uint32_t>(1, o.audio_chunk_samples);
  const double rate = o.audio.sample_rate_hz;
  for (size_t start = 0; start < pcm.size(); start += chunk) {
    const size_t len = std::min(chunk, pcm.size() - start);
    std::string bytes(2 * len, '\0');
    for (size_t i = 0; i < len; ++i) {
      const uint16_t v = static_cast<uint16_t>(pcm[start + i]);
      bytes[2 * i] = static_cast<char>(v & 0xff);
      bytes[2 * i + 1] = static_cast<char>(v >> 8);
    }
    v1::RawSample& s = out.emplace_back();
    s.set_t(static_cast<double>(start) / rate);
    v1::AudioChunk* a = s.mutable_audio();
    a->set_sample_rate_hz(o.audio.sample_rate_hz);
    a->set_channels(1);
    a->set_pcm16(std::move(bytes));
  }
}

}  // namespace

std::vector<v1::RawSample> MakeRawStreams(
    const std::vector<RawStepTruth>& steps, const RawStreamOptions& options,
    uint64_t seed) {
  std::vector<v1::RawSample> out;
  if (steps.empty() || !(options.step_seconds > 0.0)) return out;
  const double end = static_cast<double>(steps.size()) * options.step_seconds;
  Rng readings(MixSeed(seed, kRawStreamSalt + kReadings));
  Rng vision(MixSeed(seed, kRawStreamSalt + kVision));
  Rng audio(MixSeed(seed, kRawStreamSalt + kAudio));
  AddAudio(steps, options, audio, out);
  AddGripper(steps, options, end, readings, out);
  AddLaser(steps, options, end, readings, out);
  AddFrames(steps, options, vision, out);
  // Audio, gripper, laser, objects: the oneof's field order.
  std::stable_sort(out.begin(), out.end(),
                   [](const v1::RawSample& a, const v1::RawSample& b) {
                     if (a.t() != b.t()) return a.t() < b.t();
                     return a.kind_case() < b.kind_case();
                   });
  return out;
}

}  // namespace wentwrong::sim
