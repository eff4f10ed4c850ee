// The vision world model: detection frames (template recogniser and depth
// segmentation, raw.proto) become object beliefs as the paper's fused
// observation carries them: existence yes, no or unknown (unknown while
// the arm occludes the object), a smoothed position, the `on` relation and
// its offset. docs/fusion.md gives the rules.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "wentwrong/v1/observation.pb.h"
#include "wentwrong/v1/raw.pb.h"

namespace wentwrong::fusion {

// Every field has the documented default.
struct WorldModelOptions {
  // Consecutive frames an object must be missed, while not occluded,
  // before it is believed gone (hysteresis against flicker); and frames
  // it must be seen again before it is believed back.
  int misses_to_no = 3;
  int sightings_to_yes = 1;
  // Detections below this confidence are ignored.
  double min_confidence = 0.3;
  // Position smoothing: new = old + gain * (detected - old); a jump larger
  // than jump_m is taken at once (the object was moved).
  double smoothing_gain = 0.6;
  double jump_m = 0.03;
  // The arm occludes an object when the gripper is within this horizontal
  // distance of it and between its bottom and occlusion_height_m above
  // its top, or within line_of_sight_radius_m of the camera's line of
  // sight to its top, m.
  double occlusion_radius_m = 0.07;
  double occlusion_height_m = 0.25;
  double line_of_sight_radius_m = 0.05;
  // A is on B when A's bottom is within this of B's top and their
  // footprints overlap, m.
  double on_tolerance_m = 0.015;
  // Unknown segments within this of a believed object are taken as that
  // object; others are kept as segments of their own, m.
  double segment_match_m = 0.04;
  // Most objects and segments tracked (--max-objects applies to the
  // observation).
  int max_tracks = 64;
  // Reported positions and offsets are rounded to this, m.
  double quantum_m = 0.001;
};

class WorldModel {
 public:
  explicit WorldModel(const WorldModelOptions& options);

  // One camera frame, with the gripper where it was (for occlusion).
  // Frames come in time order; validation is the caller's.
  void Update(const v1::ObjectDetections& frame, const v1::Vec3& gripper);
  // Only the gripper moved (no frame this tick): occlusion is re-judged.
  void MoveGripper(const v1::Vec3& gripper);

  // One belief per known object, in the order first seen, written to
  // out->objects (replacing them). Unknown segments are not objects of the
  // observation; segments() lists them.
  void Beliefs(v1::ManipulationObservation* out) const;
  // Unknown segments currently believed in the scene: their positions.
  std::vector<v1::Vec3> segments() const;

 private:
  struct Track {
    std::string id;
    std::string type;
    v1::Vec3 size;
    v1::Existence existence = v1::EXISTENCE_YES;
    double x = 0, y = 0, z = 0;
    int misses = 0;
    int sightings = 0;
    bool seen_this_frame = false;
    int on = -1;  // index of the support track, -1: the table
  };
  WorldModelOptions options_;
  v1::Vec3 camera_;
  std::vector<Track> objects_;
  std::vector<Track> segments_;
};

}  // namespace wentwrong::fusion
