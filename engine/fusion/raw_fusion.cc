#include "engine/fusion/raw_fusion.h"

#include <algorithm>
#include <cmath>
#include <deque>
#include <limits>
#include <utility>

#include "absl/strings/str_format.h"
#include "engine/fusion/raw_validate.h"

namespace wentwrong::fusion {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

template <typename T>
struct Stamped {
  double t = 0.0;
  T value;
};

// Readings of one sensor in time order, the last before the oldest open
// window kept as the held value.
template <typename T>
using History = std::deque<Stamped<T>>;

// The reading nearest `t` among those in [from, to), or null.
template <typename T>
const Stamped<T>* NearestIn(const History<T>& h, double from, double to,
                            double t) {
  const Stamped<T>* best = nullptr;
  auto it =
      std::lower_bound(h.begin(), h.end(), from,
                       [](const Stamped<T>& s, double v) { return s.t < v; });
  for (; it != h.end() && it->t < to; ++it) {
    if (best == nullptr || std::abs(it->t - t) < std::abs(best->t - t)) {
      best = &*it;
    }
  }
  return best;
}

// The newest reading stamped before `to`, or null.
template <typename T>
const Stamped<T>* LatestBefore(const History<T>& h, double to) {
  auto it =
      std::lower_bound(h.begin(), h.end(), to,
                       [](const Stamped<T>& s, double v) { return s.t < v; });
  return it == h.begin() ? nullptr : &*std::prev(it);
}

// The reading nearest `t`, or null.
template <typename T>
const Stamped<T>* Nearest(const History<T>& h, double t) {
  return NearestIn(h, -kInf, kInf, t);
}

// Forgets readings older than the newest one stamped before `from`.
template <typename T>
void Prune(History<T>& h, double from) {
  while (h.size() > 1 && h[1].t < from) h.pop_front();
}

}  // namespace

const char* RawSensorName(RawSensor sensor) {
  switch (sensor) {
    case RawSensor::kAudio:
      return "audio";
    case RawSensor::kGripper:
      return "gripper";
    case RawSensor::kLaser:
      return "laser";
    case RawSensor::kObjects:
      return "objects";
  }
  return "unknown";
}

struct RawFusion::State {
  State(const RawFusionOptions& o, const SoundClassifier* s)
      : options(o), sound_classifier(s), world(o.world) {
    // Options should pass ValidateRawFusionOptions; values that would
    // loop or never close a tick fall back to the defaults.
    const RawFusionOptions defaults;
    if (!(options.tick_seconds > 0.0 && options.tick_seconds <= 1.0)) {
      options.tick_seconds = defaults.tick_seconds;
    }
    if (!(options.max_wait_seconds >= 0.0 &&
          options.max_wait_seconds <= 60.0)) {
      options.max_wait_seconds = defaults.max_wait_seconds;
    }
    if (!(options.max_time_jump_seconds > 0.0 &&
          options.max_time_jump_seconds <= 3600.0)) {
      options.max_time_jump_seconds = defaults.max_time_jump_seconds;
    }
    const double inverse = 1.0 / options.tick_seconds;
    ticks_per_second = std::abs(inverse - std::round(inverse)) < 1e-9
                           ? std::round(inverse)
                           : 0.0;
  }

  double TickT(int64_t k) const {
    return ticks_per_second > 0.0 ? k / ticks_per_second
                                  : k * options.tick_seconds;
  }
  double WindowStart(int64_t k) const {
    return TickT(k) - options.tick_seconds / 2.0;
  }
  double WindowEnd(int64_t k) const {
    return TickT(k) + options.tick_seconds / 2.0;
  }
  int64_t TickOf(double t) const {
    return static_cast<int64_t>(std::floor(t / options.tick_seconds + 0.5));
  }

  GripperPose PoseAt(double t) const {
    GripperPose pose;
    const Stamped<v1::GripperReading>* g = Nearest(gripper, t);
    if (g == nullptr) {
      pose.position.set_z(1e6);  // no gripper known: it occludes nothing
      return pose;
    }
    pose.position = g->value.position();
    pose.holding = Holding(options.proprio, g->value);
    pose.pushing = Pushing(options.proprio, g->value);
    return pose;
  }

  void PushAudio(const v1::RawSample& sample) {
    const v1::AudioChunk& a = sample.audio();
    if (!sound) {
      sound =
          std::make_unique<SoundStream>(sound_classifier, a.sample_rate_hz());
    }
    const std::string& pcm = a.pcm16();
    const size_t channels = a.channels();
    const size_t frames = pcm.size() / (2 * channels);
    mono.resize(frames);
    for (size_t i = 0; i < frames; ++i) {
      float sum = 0.0f;
      for (size_t c = 0; c < channels; ++c) {
        const size_t at = 2 * (i * channels + c);
        const auto lo = static_cast<uint8_t>(pcm[at]);
        const auto hi = static_cast<uint8_t>(pcm[at + 1]);
        sum += static_cast<float>(static_cast<int16_t>(lo | (hi << 8)));
      }
      mono[i] = sum / (32768.0f * static_cast<float>(channels));
    }
    sound->Push(sample.t(), mono);
  }

  void Close(std::vector<v1::Observation>* ticks);

  RawFusionOptions options;
  const SoundClassifier* sound_classifier;
  double ticks_per_second = 0.0;
  RawValidationState validation;
  RawFusionStats stats;
  bool started = false;
  int64_t open_tick = 0;

  History<v1::GripperReading> gripper;
  History<double> laser;  // fused distance
  std::deque<Stamped<v1::ObjectDetections>> frames;
  std::unique_ptr<SoundStream> sound;
  std::vector<float> mono;
  WorldModel world;
  v1::GripperState gripper_state = v1::GRIPPER_STATE_UNSPECIFIED;
  double finger = std::numeric_limits<double>::quiet_NaN();  // last tick's
};

void RawFusion::State::Close(std::vector<v1::Observation>* ticks) {
  const int64_t k = open_tick;
  const double t = TickT(k);
  const double from = WindowStart(k);
  const double to = WindowEnd(k);
  v1::Observation& obs = ticks->emplace_back();
  obs.set_t(t);
  v1::ManipulationObservation* m = obs.mutable_manipulation();

  const auto gripper_index = static_cast<int>(RawSensor::kGripper);
  if (const auto* g = NearestIn(gripper, from, to, t)) {
    FuseGripper(options.proprio, g->value, gripper_state, m, finger);
  } else if (const auto* held = LatestBefore(gripper, from)) {
    FuseGripper(options.proprio, held->value, gripper_state, m, finger);
    ++stats.missing[gripper_index];
  }
  gripper_state = m->gripper();
  if (gripper_state != v1::GRIPPER_STATE_UNSPECIFIED) {
    finger = m->finger_position();
  }

  const auto laser_index = static_cast<int>(RawSensor::kLaser);
  if (const auto* l = NearestIn(laser, from, to, t)) {
    m->set_laser_distance_m(l->value);
  } else if (const auto* held = LatestBefore(laser, from)) {
    m->set_laser_distance_m(held->value);
    ++stats.missing[laser_index];
  } else {
    m->set_laser_distance_m(options.proprio.laser_max_m);  // no return yet
  }

  if (sound) {
    if (sound->end_t() < to)
      ++stats.missing[static_cast<int>(RawSensor::kAudio)];
    m->set_sound(sound->Classify(from, to));
  } else {
    m->set_sound(v1::SOUND_CLASS_NO_SOUND);
  }

  bool framed = false;
  while (!frames.empty() && frames.front().t < to) {
    world.Update(frames.front().value, PoseAt(frames.front().t));
    frames.pop_front();
    framed = true;
  }
  if (!framed) {
    world.MoveGripper(PoseAt(t));
    if (stats.accepted[static_cast<int>(RawSensor::kObjects)] > 0) {
      ++stats.missing[static_cast<int>(RawSensor::kObjects)];
    }
  }
  world.Beliefs(m);

  ++stats.ticks;
  ++open_tick;
  Prune(gripper, to);
  Prune(laser, to);
}

RawFusion::RawFusion(const RawFusionOptions& options,
                     const SoundClassifier* sound)
    : state_(std::make_unique<State>(options, sound)) {}

RawFusion::~RawFusion() = default;

std::optional<RawRefusal> RawFusion::Add(const v1::RawSample& sample,
                                         std::vector<v1::Observation>* ticks) {
  State& s = *state_;
  const std::optional<RawSensor> sensor = SensorOf(sample);
  std::optional<RawRefusal> refusal =
      ValidateRawSample(sample, s.options, s.validation);
  const double t = sample.t();
  if (!refusal && *sensor == RawSensor::kObjects &&
      s.TickOf(t) >= s.open_tick &&
      s.frames.size() >= s.options.max_pending_frames) {
    refusal = RawRefusal{
        absl::StatusCode::kResourceExhausted, "raw.objects",
        absl::StrFormat("%u detection frames already wait for their tick",
                        s.frames.size())};
  }
  if (refusal) {
    if (sensor) {
      ++s.stats.refused[static_cast<int>(*sensor)];
    } else {
      ++s.stats.refused_no_kind;
    }
    return refusal;
  }
  const auto index = static_cast<int>(*sensor);
  ++s.stats.accepted[index];
  s.started = true;
  s.validation.newest_t = std::max(s.validation.newest_t, t);
  s.validation.last_t[index] = t;
  const bool late = t < s.WindowStart(s.open_tick);
  if (late) ++s.stats.late[index];

  switch (*sensor) {
    case RawSensor::kAudio: {
      const v1::AudioChunk& a = sample.audio();
      s.validation.sample_rate_hz = a.sample_rate_hz();
      s.validation.channels = a.channels();
      s.validation.audio_end_t =
          t + static_cast<double>(a.pcm16().size() / (2 * a.channels())) /
                  a.sample_rate_hz();
      s.PushAudio(sample);
      break;
    }
    case RawSensor::kGripper:
      s.gripper.push_back({t, sample.gripper()});
      if (s.gripper.size() > s.options.max_pending_readings) {
        s.gripper.pop_front();
      }
      break;
    case RawSensor::kLaser:
      s.laser.push_back({t, FuseLaser(s.options.proprio, sample.laser())});
      if (s.laser.size() > s.options.max_pending_readings) s.laser.pop_front();
      break;
    case RawSensor::kObjects:
      if (late) {
        s.world.Update(sample.objects(), s.PoseAt(t));  // shows from now on
      } else {
        s.frames.push_back({t, sample.objects()});
      }
      break;
  }

  while (t >= s.WindowEnd(s.open_tick) + s.options.max_wait_seconds) {
    s.Close(ticks);
  }
  return std::nullopt;
}

void RawFusion::Flush(std::vector<v1::Observation>* ticks) {
  State& s = *state_;
  if (!s.started) return;
  const int64_t last = s.TickOf(s.validation.newest_t);
  while (s.open_tick <= last) s.Close(ticks);
}

double RawFusion::open_tick_t() const {
  return state_->started ? state_->TickT(state_->open_tick) : kInf;
}

const RawFusionStats& RawFusion::stats() const { return state_->stats; }

}  // namespace wentwrong::fusion
