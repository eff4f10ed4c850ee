// The raw sensor streams behind a simulated episode (raw.proto): what the
// robot's microphone, gripper, laser and vision module delivered, at their
// own rates and out of step, before any fusion. They come from the same
// true world as the episode's fused observations and from the same vision
// detections, drawn from a random stream of their own, so asking for them
// changes nothing else the simulator makes. docs/simulator.md ("Raw
// streams") describes the rates and models.
#pragma once

#include <cstdint>
#include <vector>

#include "sim/audio_synth.h"
#include "sim/world.h"
#include "wentwrong/v1/raw.pb.h"

namespace wentwrong::sim {

// Every field has the documented default.
struct RawStreamOptions {
  AudioSynthOptions audio;
  // The episode's step, s (the simulator's 10 Hz).
  double step_seconds = 0.1;
  // Audio chunk length, samples (64 ms at 16 kHz).
  uint32_t audio_chunk_samples = 1024;
  // Reading rates, Hz, and each sensor's first reading after t = 0, s.
  double gripper_hz = 50.0;
  double gripper_offset_s = 0.007;
  double laser_hz = 40.0;
  double laser_offset_s = 0.011;
  // Camera frames come once per step, stamped this long before the step's
  // time, s (uniform between the two; never before t = 0).
  double camera_min_lead_s = 0.01;
  double camera_max_lead_s = 0.045;
  // Gripper reading noise (finger 0..100 units; force N while something
  // presses the fingers, and the idle sensor's floor, the absolute value
  // of that noise; position from forward kinematics, m per axis), laser
  // noise m.
  double finger_noise = 0.4;
  double force_noise_n = 0.35;
  double idle_force_noise_n = 0.1;
  double gripper_position_noise_m = 0.0005;
  double laser_noise_m = 0.002;
  // The laser's chance per reading of no return, reported as its maximum
  // range, m.
  double laser_dropout_prob = 0.01;
  double laser_max_m = 0.80;
  // Head camera position jitter per frame (standard deviation per axis), m.
  double camera_jitter_m = 0.001;
  // A template detection's confidence: uniform in mean ± spread.
  double detection_confidence = 0.9;
  double detection_confidence_spread = 0.05;
  // Depth segmentation reports unknown segments in the clutter after a
  // collapse: chance per frame, and how many at most (1..max, uniform).
  double clutter_segment_prob = 0.3;
  int max_clutter_segments = 2;
  // A segment lies within this horizontal distance of the clutter's
  // centre, on the table; its extent per axis is uniform in min..max, m;
  // its confidence uniform in min..max.
  double segment_radius_m = 0.2;
  double segment_min_size_m = 0.02;
  double segment_max_size_m = 0.07;
  double segment_min_confidence = 0.3;
  double segment_max_confidence = 0.7;
  // Impacts start within this window around their step's time, s (the
  // fused tick's sound window is step ± step_seconds / 2), with a
  // strength uniform in min..1.
  double impact_min_offset_s = -0.045;
  double impact_max_offset_s = 0.015;
  double impact_min_strength = 0.6;
};

// What the simulator records per step for the raw streams (filled by the
// episode runner; see SimulatedEpisode::raw_truth).
struct RawStepTruth {
  Vec3d gripper;            // true gripper centre
  double finger = 100.0;    // true finger position, 0..100
  double force_n = 0.0;     // true grip force
  double laser_m = 0.8;     // true laser distance
  double ego_effort = 0.0;  // 0..1, EgoEffort (sensors.h)
  int drop_impacts = 0;     // impacts this step (SoundModel::last_impacts)
  bool clutter = false;     // a collapse has scattered objects ...
  Vec3d clutter_center;     // ... around this point
  // The vision module's detections this step (before any tracking): what
  // the template recogniser reported, as the sim's VisionModel drew them
  // (VisionModel::detections).
  v1::ObjectDetections detections;
};

// The raw samples of an episode with truth `steps` (one per step, step k
// at t = k * step_seconds), sorted by time (ties: audio, gripper, laser,
// objects). They span [0, steps.size() * step_seconds): audio chunks cover
// it exactly (the last may be shorter); gripper and laser readings
// interpolate the step values linearly (holding the last one after the
// last step), plus noise; camera frame k is steps[k].detections with
// confidences, camera jitter and any clutter segments. `seed` is the
// episode's (SimulatedEpisode::seed): every draw comes from streams
// MixSeed(seed, kRawStreamSalt + j), never from the episode's own, so the
// result is deterministic for it. Empty for no steps. Thread-safe.
inline constexpr uint64_t kRawStreamSalt = 0x7261770000000000ULL;  // "raw"
std::vector<v1::RawSample> MakeRawStreams(
    const std::vector<RawStepTruth>& steps, const RawStreamOptions& options,
    uint64_t seed);

}  // namespace wentwrong::sim
