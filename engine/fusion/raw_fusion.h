// RawFusion: one session's raw sensor samples (raw.proto) fused onto the
// 10 Hz observation tick. Audio becomes a sound class (sound.h), gripper
// readings the gripper state, finger position and normalised force
// (proprioception.h), laser readings the laser distance, and detection
// frames the world model's object beliefs (world_model.h).
//
// Ticks are at t_k = k * tick_seconds. Tick k gathers the samples stamped
// in its window [t_k - tick/2, t_k + tick/2). A tick closes, and its
// observation is produced, once any sensor has delivered a sample stamped
// at or after the window's end + max_wait_seconds (robot time, so a replay
// fuses exactly as the live run did), or at Flush. One slow or silent
// sensor therefore delays a tick by at most max_wait_seconds of the other
// sensors' time and never stalls the session.
//
// What arrives after its tick closed is late: counted, and used from the
// next open tick on (a late detection frame still updates the world model;
// a late gripper or laser reading only becomes the held value). A tick
// whose window has no sample of a sensor that reported before holds that
// sensor's last value (counted as missing). Each sensor's own samples must
// come in time order: a sample stamped before the previous one of the same
// sensor is refused (time going back), as is anything that does not
// validate. A refused sample changes nothing and the session goes on.
//
// Not thread-safe: one RawFusion per session, driven by its thread.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "engine/fusion/proprioception.h"
#include "engine/fusion/sound.h"
#include "engine/fusion/world_model.h"
#include "wentwrong/v1/observation.pb.h"
#include "wentwrong/v1/raw.pb.h"

namespace wentwrong::fusion {

// Every limit is a wentwrongd flag (docs/fusion.md gives each default).
struct RawFusionOptions {
  // The observation tick, s (10 Hz).
  double tick_seconds = 0.1;
  // How long, in the other sensors' time, a tick waits for late samples
  // (--raw-max-wait), s.
  double max_wait_seconds = 0.3;
  // Largest audio chunk accepted, bytes of PCM (--max-audio-chunk-bytes):
  // 64 KiB is 2 s of 16 kHz mono.
  uint32_t max_audio_chunk_bytes = 65536;
  // Sample rates accepted, Hz.
  uint32_t min_sample_rate_hz = 8000;
  uint32_t max_sample_rate_hz = 48000;
  // Most detections in one frame (--max-detections).
  uint32_t max_detections = 64;
  // Longest detection id and type, bytes (--max-id-bytes; a session sets it
  // from SessionOptions::max_id_bytes): longer is refused with
  // INVALID_ARGUMENT naming the field.
  uint32_t max_id_bytes = 128;
  // A sample may be at most this far ahead of the newest sample so far, s
  // (--raw-max-time-jump): one bad timestamp must not close thousands of
  // empty ticks.
  double max_time_jump_seconds = 5.0;
  // Most detection frames waiting for their tick to close; a frame beyond
  // is refused (RESOURCE_EXHAUSTED). 10 Hz frames and the default wait keep
  // 4 or 5 waiting.
  uint32_t max_pending_frames = 256;
  // Most gripper (and, apart, laser) readings kept for the open ticks; the
  // oldest is forgotten beyond. 50 Hz readings keep about 20.
  uint32_t max_pending_readings = 4096;
  ProprioceptionOptions proprio;
  WorldModelOptions world;
  SoundOptions sound;
};

// Why a sample was refused: a grpc-style code (INVALID_ARGUMENT for bad
// values, OUT_OF_RANGE for time going back or jumping ahead,
// RESOURCE_EXHAUSTED for an oversize chunk or frame), the field at fault
// ("raw.audio.sample_rate_hz", "raw.objects.detections[2].position.x",
// "raw.t") and a message for people that names the value.
struct RawRefusal {
  absl::StatusCode code = absl::StatusCode::kInvalidArgument;
  std::string field;
  std::string message;
};

// The sensors RawFusion knows, for counters.
enum class RawSensor { kAudio = 0, kGripper = 1, kLaser = 2, kObjects = 3 };
inline constexpr int kNumRawSensors = 4;
const char* RawSensorName(RawSensor sensor);  // "audio", "gripper", ...

// Counters since the session started, per sensor (RawSensor order).
struct RawFusionStats {
  uint64_t accepted[kNumRawSensors] = {};
  uint64_t refused[kNumRawSensors] = {};
  uint64_t late[kNumRawSensors] = {};     // arrived after their tick closed
  uint64_t missing[kNumRawSensors] = {};  // ticks that held the last value
  uint64_t ticks = 0;                     // observations produced
  uint64_t refused_no_kind = 0;           // samples with no kind set
};

class RawFusion {
 public:
  // `sound` classifies the audio; it must outlive this object. Null: the
  // model set has no sound classifier and every tick's sound is NO_SOUND
  // (audio is still validated and counted). `options` should pass
  // ValidateRawFusionOptions (raw_validate.h); a tick, wait or time jump
  // out of its range is taken at its default.
  RawFusion(const RawFusionOptions& options, const SoundClassifier* sound);
  ~RawFusion();
  RawFusion(const RawFusion&) = delete;
  RawFusion& operator=(const RawFusion&) = delete;

  // Validates `sample` and takes it in. Appends to `ticks` the
  // observations of every tick the sample closed, in time order (t set,
  // manipulation filled but for `action`, which the session adds from the
  // plan). On a refusal nothing changes and nothing is appended.
  [[nodiscard]] std::optional<RawRefusal> Add(
      const v1::RawSample& sample, std::vector<v1::Observation>* ticks);

  // Closes every open tick up to the newest sample's window (the episode
  // ended), appending their observations. Idempotent.
  void Flush(std::vector<v1::Observation>* ticks);

  // The time of the oldest tick not yet closed; +infinity before the first
  // sample.
  double open_tick_t() const;
  const RawFusionStats& stats() const;

 private:
  struct State;
  std::unique_ptr<State> state_;
};

}  // namespace wentwrong::fusion
