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
  // Audio chunk length, samples (64 ms at 16 kHz).
  uint32_t audio_chunk_samples = 1024;
  // Reading rates, Hz, and each sensor's first reading after t = 0, s.
  double gripper_hz = 50.0;
  double gripper_offset_s = 0.007;
  double laser_hz = 40.0;
  double laser_offset_s = 0.011;
  // Camera frames come once per step, stamped this long before the step's
  // time, s (uniform between the two).
  double camera_min_lead_s = 0.01;
  double camera_max_lead_s = 0.045;
  // Gripper reading noise (finger 0..100 units, force N), laser noise m.
  double finger_noise = 0.4;
  double force_noise_n = 0.35;
  double laser_noise_m = 0.002;
  // Depth segmentation reports unknown segments in the clutter after a
  // collapse: chance per frame, and how many at most.
  double clutter_segment_prob = 0.3;
  int max_clutter_segments = 2;
};

// What the simulator records per step for the raw streams (filled by the
// episode runner; see SimulatedEpisode::raw_truth).
struct RawStepTruth {
  Vec3d gripper;            // true gripper centre
  double finger = 100.0;    // true finger position, 0..100
  double force_n = 0.0;     // true grip force
  double laser_m = 0.8;     // true laser distance
  double ego_effort = 0.0;  // 0..1
  int drop_impacts = 0;     // impacts starting this step
  bool clutter = false;
  Vec3d clutter_center;
  // The vision module's detections this step (before any tracking): what
  // the template recogniser reported, as the sim's VisionModel drew them.
  v1::ObjectDetections detections;
};

// The raw samples of an episode with truth `steps` (10 Hz), sorted by time
// (ties: audio, gripper, laser, objects). Deterministic for `seed`.
std::vector<v1::RawSample> MakeRawStreams(
    const std::vector<RawStepTruth>& steps, const RawStreamOptions& options,
    uint64_t seed);

}  // namespace wentwrong::sim
