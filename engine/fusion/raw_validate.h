// Validation of raw samples (raw.proto) before RawFusion takes them in:
// every rule names the field at fault and the value. docs/fusion.md lists
// the rules. Pure functions: thread-safe.
#pragma once

#include <cstdint>
#include <limits>
#include <optional>

#include "absl/status/status.h"
#include "engine/fusion/raw_fusion.h"
#include "wentwrong/v1/raw.pb.h"

namespace wentwrong::fusion {

// What validation needs to know of the session so far.
struct RawValidationState {
  // The newest sample's time of any sensor (0 before the first: a sample
  // may be at most max_time_jump_seconds after the episode's start).
  double newest_t = 0.0;
  // Each sensor's previous sample time (RawSensor order), -inf before one.
  double last_t[kNumRawSensors] = {-std::numeric_limits<double>::infinity(),
                                   -std::numeric_limits<double>::infinity(),
                                   -std::numeric_limits<double>::infinity(),
                                   -std::numeric_limits<double>::infinity()};
  // The session's audio format (0 before the first chunk) and the time just
  // after the previous chunk's last sample.
  uint32_t sample_rate_hz = 0;
  uint32_t channels = 0;
  double audio_end_t = -std::numeric_limits<double>::infinity();
};

// InvalidArgument naming the first field of `options` out of its range
// (e.g. "tick_seconds", "world.misses_to_no", "sound.mel_bands"): the tick
// in (0, 1] s, the wait in [0, 60] s, the time jump in (0, 3600] s, counts
// and byte limits >= 1, min_sample_rate_hz <= max_sample_rate_hz,
// proprioception thresholds inside 0..100 with closed_below <=
// open_above, positive ranges, distances >= 0, world counts >= 1, the
// confidence threshold in 0..1, the smoothing gain in (0, 1], a positive
// quantum, and sound options that pass ValidateSoundOptions.
[[nodiscard]] absl::Status ValidateRawFusionOptions(
    const RawFusionOptions& options);

// The sensor of a sample's kind; nullopt when the kind is not set.
std::optional<RawSensor> SensorOf(const v1::RawSample& sample);

// Nullopt when `sample` may be taken in given `state`, else why not:
// INVALID_ARGUMENT for a missing kind, a non-finite or negative time or
// value, a sample rate of 0, outside [min, max] or changing, 0 or more than
// 2 channels or a changing count, empty PCM or a byte count that is not a
// multiple of 2 * channels, a detection without a source, a detection id
// or type over max_id_bytes, a template without an id, a duplicate id in a
// frame, a negative size, a confidence
// outside 0..1, a finger position outside 0..100 or a negative force or
// distance; OUT_OF_RANGE for time going back for the sample's sensor, an
// audio chunk starting before the previous one ended, or a time more than
// max_time_jump_seconds after the newest sample; RESOURCE_EXHAUSTED for a
// chunk over max_audio_chunk_bytes or a frame over max_detections.
std::optional<RawRefusal> ValidateRawSample(const v1::RawSample& sample,
                                            const RawFusionOptions& options,
                                            const RawValidationState& state);

}  // namespace wentwrong::fusion
