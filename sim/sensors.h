// Sensor models: what the robot's fused observation reports about the true
// world. Vision (the head RGB-D camera's object beliefs), the microphone's
// sound classifier, the gripper laser and the gripper's own state.
#pragma once

#include <deque>
#include <vector>

#include "sim/random.h"
#include "sim/world.h"
#include "wentwrong/v1/observation.pb.h"
#include "wentwrong/v1/raw.pb.h"

namespace wentwrong::sim {

// Every field has the documented default.
struct VisionOptions {
  // Position noise (standard deviation per axis) of a detection, m: in a
  // tidy scene, in the clutter after a collapse, and while a person's hand
  // holds the object.
  double position_noise_m = 0.004;
  double clutter_position_noise_m = 0.015;
  double handled_position_noise_m = 0.010;
  // Missed detections come in streaks (a two-state chain per object): the
  // chance per step that a visible object starts being missed, and that a
  // streak goes on. Higher in clutter.
  double miss_start_prob = 0.008;
  double miss_continue_prob = 0.55;
  double clutter_miss_start_prob = 0.06;
  double clutter_miss_continue_prob = 0.70;
  // Extra chance per step of missing an object a hand is holding or that
  // is falling (motion blur, the hand in the way).
  double handled_miss_prob = 0.35;
  double falling_miss_prob = 0.50;
  // Chance per step of a false detection of an object that is not there
  // (reported where it was last believed). Higher in clutter.
  double false_detection_prob = 0.01;
  double clutter_false_detection_prob = 0.05;
  // The clutter after a collapse affects objects within this horizontal
  // distance of the fallen tower, m.
  double clutter_radius_m = 0.25;
  // Consecutive missed steps before an object is believed gone.
  int misses_to_no = 3;
  // The arm occludes an object (existence unknown) when the gripper is
  // within this horizontal distance of it and no higher than
  // occlusion_height_m above its top, m.
  double occlusion_radius_m = 0.07;
  double occlusion_height_m = 0.25;
  // ... or when the gripper is within this distance of the camera's line of
  // sight to the object's top, m.
  double line_of_sight_radius_m = 0.05;
  // Reported positions are rounded to this (a power of ten), m.
  double quantum_m = 0.001;
};

// The sound classifier's confusions. Every field has the documented
// default; the rest of each row's probability goes to "no sound".
struct SoundOptions {
  // The arm makes ego noise when the gripper moves more than this in a
  // step, m, or the fingers move.
  double ego_motion_m = 0.004;
  // A drop while the arm is quiet: P(drop), P(ego noise).
  double drop_as_drop = 0.85;
  double drop_as_ego = 0.05;
  // A drop while the arm moves (masked by its noise): P(drop), P(ego).
  double masked_drop_as_drop = 0.60;
  double masked_drop_as_ego = 0.35;
  // Ego noise alone: P(ego noise), P(drop).
  double ego_as_ego = 0.80;
  double ego_as_drop = 0.02;
  // Silence: P(ego noise), P(drop).
  double quiet_as_ego = 0.02;
  double quiet_as_drop = 0.01;
};

struct ProprioOptions {
  // Laser noise (standard deviation), m; chance per step of no return, when
  // the laser reports its maximum range, m; reports rounded to 1 mm.
  double laser_noise_m = 0.002;
  double laser_dropout_prob = 0.01;
  double laser_max_m = 0.80;
  // Finger position noise, 0..100 units.
  double finger_noise = 0.4;
  // Force noise in 0..100 units while something presses the fingers, and
  // the idle sensor's noise floor.
  double force_noise = 1.0;
  double idle_force_noise = 0.3;
  // The force sensor's range, N (reported normalised to 0..100).
  double force_range_n = 35.0;
};

struct SensorOptions {
  VisionOptions vision;
  SoundOptions sound;
  ProprioOptions proprio;
};

// The vision module's world model: a belief per object, updated every step
// from detections. Objects are reported in the world's order.
class VisionModel {
 public:
  // Starts with every object of `initial` believed where it is.
  VisionModel(const VisionOptions& options, const WorldOptions& world_options,
              const World& initial);

  // Updates the beliefs from `world` and writes one ObjectBelief per object
  // to out->objects (replacing what was there).
  void Observe(const World& world, Rng& rng, v1::ManipulationObservation* out);

  // Whether the arm hides object `i` from the camera (visual updates for it
  // suspended: existence unknown).
  bool Occluded(const World& world, int i) const;

  // The template recogniser's detections behind the last Observe: one
  // SOURCE_TEMPLATE detection per object detected that step (a false
  // detection too, at the believed place), in the world's order, with the
  // noisy position as drawn (unrounded) and the object's size; confidence
  // is left 0 for the raw streams to fill. Occluded and missed objects are
  // absent. The camera position is WorldOptions'. Observing draws nothing
  // extra for them.
  const v1::ObjectDetections& detections() const { return detections_; }

 private:
  struct Track {
    v1::Existence existence = v1::EXISTENCE_YES;
    Vec3d pos;
    int misses = 0;
    bool missing = false;   // inside a streak of missed detections
    bool detected = false;  // detected this step
    int on = -1;            // believed support, -1: none
  };
  void Update(const World& world, int i, Rng& rng);
  void UpdateRelation(const World& world, int i);

  const VisionOptions options_;
  const WorldOptions world_options_;
  std::vector<Track> tracks_;
  v1::ObjectDetections detections_;
};

// How hard the arm's motors work in a step, 0 (still) .. 1: 0 unless the
// arm makes ego noise (the gripper moved more than ego_motion_m or the
// fingers moved); then 0.5 (fingers alone) rising with the gripper's
// travel to 1 at 2 cm per step (0.2 m/s, the free-space speed).
double EgoEffort(const SoundOptions& options, double gripper_moved_m,
                 bool fingers_moving);

// The microphone's classified sound, one verdict per step.
class SoundModel {
 public:
  explicit SoundModel(const SoundOptions& options) : options_(options) {}
  // A drop sound lasting `steps` steps starts this step. For the raw
  // audio it is `steps` impacts, one in each of those steps.
  void AddDrop(int steps);
  // The classifier's verdict for this step given how much the arm moved.
  v1::SoundClass Classify(double gripper_moved_m, bool fingers_moving,
                          Rng& rng);
  // Impacts in the step the last Classify judged (drop sounds overlapping
  // add up). Draws nothing.
  int last_impacts() const { return last_impacts_; }

 private:
  const SoundOptions options_;
  int drop_steps_left_ = 0;
  std::deque<int> impacts_ahead_;  // [0]: impacts of the coming step
  int last_impacts_ = 0;
};

// Fills the laser, gripper state, finger position and force of `out` from
// the world, with noise.
void ReadProprioception(const ProprioOptions& options, const World& world,
                        Rng& rng, v1::ManipulationObservation* out);

}  // namespace wentwrong::sim
