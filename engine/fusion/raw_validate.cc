#include "engine/fusion/raw_validate.h"

#include <cmath>
#include <string>
#include <string_view>
#include <unordered_set>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "engine/core/quote.h"

namespace wentwrong::fusion {
namespace {

RawRefusal Refuse(absl::StatusCode code, std::string field,
                  std::string message) {
  return RawRefusal{code, std::move(field), std::move(message)};
}

RawRefusal Invalid(std::string field, std::string message) {
  return Refuse(absl::StatusCode::kInvalidArgument, std::move(field),
                std::move(message));
}

std::optional<RawRefusal> CheckFinite(const std::string& field, double v) {
  if (std::isfinite(v)) return std::nullopt;
  return Invalid(field,
                 absl::StrFormat("%s is %f: not a finite number", field, v));
}

std::optional<RawRefusal> CheckVec(const std::string& field, const v1::Vec3& v,
                                   bool non_negative) {
  const double values[] = {v.x(), v.y(), v.z()};
  const char* axes[] = {"x", "y", "z"};
  for (int i = 0; i < 3; ++i) {
    const std::string f = field + "." + axes[i];
    if (auto r = CheckFinite(f, values[i])) return r;
    if (non_negative && values[i] < 0.0) {
      return Invalid(f, absl::StrFormat("%s is %g: a size is never negative", f,
                                        values[i]));
    }
  }
  return std::nullopt;
}

std::optional<RawRefusal> CheckAudio(const v1::AudioChunk& a, double t,
                                     const RawFusionOptions& options,
                                     const RawValidationState& state) {
  const uint32_t rate = a.sample_rate_hz();
  if (rate == 0 || rate < options.min_sample_rate_hz ||
      rate > options.max_sample_rate_hz) {
    return Invalid("raw.audio.sample_rate_hz",
                   absl::StrFormat("sample rate %u Hz is outside %u..%u Hz",
                                   rate, options.min_sample_rate_hz,
                                   options.max_sample_rate_hz));
  }
  if (state.sample_rate_hz != 0 && rate != state.sample_rate_hz) {
    return Invalid("raw.audio.sample_rate_hz",
                   absl::StrFormat("sample rate changed from %u Hz to %u Hz "
                                   "within the session",
                                   state.sample_rate_hz, rate));
  }
  const uint32_t channels = a.channels();
  if (channels == 0 || channels > 2) {
    return Invalid(
        "raw.audio.channels",
        absl::StrFormat("%u channels: 1 or 2 are accepted", channels));
  }
  if (state.channels != 0 && channels != state.channels) {
    return Invalid("raw.audio.channels",
                   absl::StrFormat("channel count changed from %u to %u "
                                   "within the session",
                                   state.channels, channels));
  }
  const size_t bytes = a.pcm16().size();
  if (bytes == 0) return Invalid("raw.audio.pcm16", "empty audio chunk");
  if (bytes > options.max_audio_chunk_bytes) {
    return Refuse(absl::StatusCode::kResourceExhausted, "raw.audio.pcm16",
                  absl::StrFormat("chunk of %u bytes is over the limit of %u "
                                  "bytes (--max-audio-chunk-bytes)",
                                  bytes, options.max_audio_chunk_bytes));
  }
  if (bytes % (2 * channels) != 0) {
    return Invalid("raw.audio.pcm16",
                   absl::StrFormat("%u bytes of PCM16 is not a whole number "
                                   "of %u-channel sample frames (%u bytes "
                                   "each)",
                                   bytes, channels, 2 * channels));
  }
  // Half a sample of slack for timestamps rounded by the sender.
  if (t < state.audio_end_t - 0.5 / rate) {
    return Refuse(absl::StatusCode::kOutOfRange, "raw.t",
                  absl::StrFormat("audio chunk at t=%.6f s overlaps the "
                                  "previous one, which ends at %.6f s",
                                  t, state.audio_end_t));
  }
  return std::nullopt;
}

std::optional<RawRefusal> CheckDetections(const v1::ObjectDetections& f,
                                          const RawFusionOptions& options) {
  if (auto r =
          CheckVec("raw.objects.camera_position", f.camera_position(), false)) {
    return r;
  }
  if (f.detections_size() > static_cast<int>(options.max_detections)) {
    return Refuse(absl::StatusCode::kResourceExhausted,
                  "raw.objects.detections",
                  absl::StrFormat("%d detections in one frame: the limit is "
                                  "%u (--max-detections)",
                                  f.detections_size(), options.max_detections));
  }
  std::unordered_set<std::string_view> ids;
  for (int i = 0; i < f.detections_size(); ++i) {
    const v1::ObjectDetection& d = f.detections(i);
    const std::string field = absl::StrFormat("raw.objects.detections[%d]", i);
    if (d.source() != v1::ObjectDetection::SOURCE_TEMPLATE &&
        d.source() != v1::ObjectDetection::SOURCE_SEGMENT) {
      return Invalid(field + ".source",
                     absl::StrFormat("%s.source is %d: TEMPLATE or SEGMENT",
                                     field, static_cast<int>(d.source())));
    }
    if (auto r = CheckVec(field + ".position", d.position(), false)) return r;
    if (auto r = CheckVec(field + ".size", d.size(), true)) return r;
    const double c = d.confidence();
    if (!(c >= 0.0 && c <= 1.0)) {
      return Invalid(
          field + ".confidence",
          absl::StrFormat("%s.confidence is %g: outside 0..1", field, c));
    }
    const std::pair<const char*, const std::string*> names[] = {
        {"id", &d.id()}, {"type", &d.type()}};
    for (const auto& [name, value] : names) {
      if (value->size() > options.max_id_bytes) {
        return Invalid(
            absl::StrCat(field, ".", name),
            absl::StrFormat("%s.%s is %u bytes (%s); at most %u are allowed "
                            "(--max-id-bytes)",
                            field, name, value->size(), QuoteClient(*value),
                            options.max_id_bytes));
      }
    }
    if (d.source() == v1::ObjectDetection::SOURCE_TEMPLATE) {
      if (d.id().empty()) {
        return Invalid(field + ".id", field +
                                          ": a template detection "
                                          "without an object id");
      }
      if (!ids.insert(d.id()).second) {
        return Invalid(field + ".id",
                       absl::StrFormat("%s.id %s is detected twice in "
                                       "one frame",
                                       field, QuoteClient(d.id())));
      }
    }
  }
  return std::nullopt;
}

std::optional<RawRefusal> CheckGripper(const v1::GripperReading& g) {
  const double finger = g.finger_position();
  if (!(finger >= 0.0 && finger <= 100.0)) {
    return Invalid(
        "raw.gripper.finger_position",
        absl::StrFormat("finger position %g is outside 0..100", finger));
  }
  if (auto r = CheckFinite("raw.gripper.force_n", g.force_n())) return r;
  if (g.force_n() < 0.0) {
    return Invalid("raw.gripper.force_n",
                   absl::StrFormat("force %g N is negative", g.force_n()));
  }
  return CheckVec("raw.gripper.position", g.position(), false);
}

std::optional<RawRefusal> CheckLaser(const v1::LaserReading& l) {
  if (auto r = CheckFinite("raw.laser.distance_m", l.distance_m())) return r;
  if (l.distance_m() < 0.0) {
    return Invalid(
        "raw.laser.distance_m",
        absl::StrFormat("distance %g m is negative", l.distance_m()));
  }
  return std::nullopt;
}

}  // namespace

namespace {

// Whether v is finite and in [lo, hi] (open at lo when `open_lo`).
bool InRange(double v, double lo, double hi, bool open_lo = false) {
  return std::isfinite(v) && (open_lo ? v > lo : v >= lo) && v <= hi;
}

absl::Status Bad(const std::string& field, double v, const std::string& range) {
  return absl::InvalidArgumentError(absl::StrFormat(
      "raw fusion option %s is %g: must be %s", field, v, range));
}

}  // namespace

absl::Status ValidateRawFusionOptions(const RawFusionOptions& o) {
  constexpr double kBig = 1e9;
  if (!InRange(o.tick_seconds, 0.0, 1.0, true)) {
    return Bad("tick_seconds", o.tick_seconds, "in (0, 1]");
  }
  if (!InRange(o.max_wait_seconds, 0.0, 60.0)) {
    return Bad("max_wait_seconds", o.max_wait_seconds, "in [0, 60]");
  }
  if (!InRange(o.max_time_jump_seconds, 0.0, 3600.0, true)) {
    return Bad("max_time_jump_seconds", o.max_time_jump_seconds,
               "in (0, 3600]");
  }
  if (o.max_audio_chunk_bytes < 4) {
    return Bad("max_audio_chunk_bytes", o.max_audio_chunk_bytes, ">= 4");
  }
  if (o.min_sample_rate_hz < 1 || o.min_sample_rate_hz > o.max_sample_rate_hz) {
    return Bad("min_sample_rate_hz", o.min_sample_rate_hz,
               ">= 1 and <= max_sample_rate_hz");
  }
  if (o.max_detections < 1) return Bad("max_detections", 0, ">= 1");
  if (o.max_id_bytes < 1) return Bad("max_id_bytes", 0, ">= 1");
  if (o.max_pending_frames < 1) return Bad("max_pending_frames", 0, ">= 1");
  if (o.max_pending_readings < 1) {
    return Bad("max_pending_readings", 0, ">= 1");
  }
  const ProprioceptionOptions& p = o.proprio;
  if (!InRange(p.force_range_n, 0.0, kBig, true)) {
    return Bad("proprio.force_range_n", p.force_range_n, "> 0");
  }
  if (!InRange(p.open_above, 0.0, 100.0)) {
    return Bad("proprio.open_above", p.open_above, "in 0..100");
  }
  if (!InRange(p.closed_below, 0.0, p.open_above)) {
    return Bad("proprio.closed_below", p.closed_below, "in 0..open_above");
  }
  if (!InRange(p.hold_force_n, 0.0, kBig)) {
    return Bad("proprio.hold_force_n", p.hold_force_n, ">= 0");
  }
  if (!InRange(p.hold_min_finger, 0.0, 100.0)) {
    return Bad("proprio.hold_min_finger", p.hold_min_finger, "in 0..100");
  }
  if (!InRange(p.moving_units, 0.0, 100.0)) {
    return Bad("proprio.moving_units", p.moving_units, "in 0..100");
  }
  if (!InRange(p.laser_max_m, 0.0, kBig, true)) {
    return Bad("proprio.laser_max_m", p.laser_max_m, "> 0");
  }
  const WorldModelOptions& w = o.world;
  if (w.misses_to_no < 1)
    return Bad("world.misses_to_no", w.misses_to_no, ">= 1");
  if (w.sightings_to_yes < 1) {
    return Bad("world.sightings_to_yes", w.sightings_to_yes, ">= 1");
  }
  if (!InRange(w.min_confidence, 0.0, 1.0)) {
    return Bad("world.min_confidence", w.min_confidence, "in 0..1");
  }
  if (!InRange(w.smoothing_gain, 0.0, 1.0, true)) {
    return Bad("world.smoothing_gain", w.smoothing_gain, "in (0, 1]");
  }
  const std::pair<const char*, double> distances[] = {
      {"world.jump_m", w.jump_m},
      {"world.occlusion_radius_m", w.occlusion_radius_m},
      {"world.occlusion_height_m", w.occlusion_height_m},
      {"world.line_of_sight_radius_m", w.line_of_sight_radius_m},
      {"world.occlusion_margin_m", w.occlusion_margin_m},
      {"world.hold_match_m", w.hold_match_m},
      {"world.on_tolerance_m", w.on_tolerance_m},
      {"world.segment_match_m", w.segment_match_m}};
  for (const auto& [field, v] : distances) {
    if (!InRange(v, 0.0, kBig)) return Bad(field, v, ">= 0");
  }
  if (w.max_tracks < 1) return Bad("world.max_tracks", w.max_tracks, ">= 1");
  if (!InRange(w.quantum_m, 0.0, 1.0, true)) {
    return Bad("world.quantum_m", w.quantum_m, "in (0, 1]");
  }
  if (absl::Status s = ValidateSoundOptions(o.sound); !s.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat("raw fusion option sound: ", s.message()));
  }
  return absl::OkStatus();
}

std::optional<RawSensor> SensorOf(const v1::RawSample& sample) {
  switch (sample.kind_case()) {
    case v1::RawSample::kAudio:
      return RawSensor::kAudio;
    case v1::RawSample::kGripper:
      return RawSensor::kGripper;
    case v1::RawSample::kLaser:
      return RawSensor::kLaser;
    case v1::RawSample::kObjects:
      return RawSensor::kObjects;
    case v1::RawSample::KIND_NOT_SET:
      break;
  }
  return std::nullopt;
}

std::optional<RawRefusal> ValidateRawSample(const v1::RawSample& sample,
                                            const RawFusionOptions& options,
                                            const RawValidationState& state) {
  const std::optional<RawSensor> sensor = SensorOf(sample);
  if (!sensor) {
    return Invalid("raw.kind",
                   "sample carries no audio, gripper, laser or objects");
  }
  const double t = sample.t();
  if (auto r = CheckFinite("raw.t", t)) return r;
  if (t < 0.0) {
    return Invalid("raw.t", absl::StrFormat("t=%g s is before the episode "
                                            "started",
                                            t));
  }
  const double last = state.last_t[static_cast<int>(*sensor)];
  if (t < last) {
    return Refuse(absl::StatusCode::kOutOfRange, "raw.t",
                  absl::StrFormat("%s time going back: t=%.6f s after a "
                                  "sample at %.6f s",
                                  RawSensorName(*sensor), t, last));
  }
  if (t > state.newest_t + options.max_time_jump_seconds) {
    return Refuse(
        absl::StatusCode::kOutOfRange, "raw.t",
        absl::StrFormat("t=%.6f s jumps more than %g s past the "
                        "newest sample (%.6f s; "
                        "--raw-max-time-jump)",
                        t, options.max_time_jump_seconds, state.newest_t));
  }
  switch (*sensor) {
    case RawSensor::kAudio:
      return CheckAudio(sample.audio(), t, options, state);
    case RawSensor::kGripper:
      return CheckGripper(sample.gripper());
    case RawSensor::kLaser:
      return CheckLaser(sample.laser());
    case RawSensor::kObjects:
      return CheckDetections(sample.objects(), options);
  }
  return std::nullopt;
}

}  // namespace wentwrong::fusion
