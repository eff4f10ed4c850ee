// The vision world model: detection frames (template recogniser and depth
// segmentation, raw.proto) become object beliefs as the paper's fused
// observation carries them: existence yes, no or unknown (unknown while
// the arm occludes the object or the gripper holds it), a position, the
// `on` relation and its offset. It mirrors the simulator's VisionModel
// (sim/sensors.h), whose fused observations the models were trained on.
// docs/fusion.md gives the rules. Not thread-safe: one per session.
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
  // than jump_m is taken at once (the object was moved), as is the first
  // sighting after the object was not believed present. The default gain
  // of 1 reports each detection as it is, as the simulator's world model
  // does: the shipped models learnt from unsmoothed beliefs, and a gain of
  // 0.6 makes the CRF engines disagree with the fused path on up to 30% of
  // episodes (docs/fusion.md). Lower it for detections noisier than those.
  double smoothing_gain = 1.0;
  double jump_m = 0.03;
  // The arm occludes an object when the gripper is within this horizontal
  // distance of it and between its bottom and occlusion_height_m above
  // its top, or within line_of_sight_radius_m of the camera's line of
  // sight to its top, m.
  double occlusion_radius_m = 0.07;
  double occlusion_height_m = 0.25;
  double line_of_sight_radius_m = 0.05;
  // Believed positions are a few mm off the truth: an object the frame
  // does not list is taken as occluded (not missed) within this much more
  // of each occlusion distance, m. A listed object is seen whatever the
  // geometry says.
  double occlusion_margin_m = 0.01;
  // When the fingers start holding something, the object believed present
  // whose centre is nearest the gripper horizontally, within this, is the
  // one held, m (the arm grasps within 2.5 cm of the centre). A held
  // object is taken to follow the gripper; while the fingers push, the
  // objects in the gripper's occlusion box ahead of its motion are taken
  // to move with it. Either way the reported position stays the last one
  // seen, as the simulator keeps it; only occlusion is judged at the
  // moved place.
  double hold_match_m = 0.04;
  // A is on B when A's bottom is within this of B's top and their
  // footprints overlap, m.
  double on_tolerance_m = 0.015;
  // Unknown segments within this of a believed object are taken as that
  // object; others are kept as segments of their own, m.
  double segment_match_m = 0.04;
  // Most objects and segments tracked together; detections of new ones
  // beyond it are dropped (counted by dropped()). --max-objects applies to
  // the observation.
  int max_tracks = 64;
  // Reported positions and offsets are rounded to this (a power of ten), m.
  double quantum_m = 0.001;
};

// Where the gripper is and whether its fingers hold something or push
// something (proprioception.h Holding and Pushing), at a frame's time.
struct GripperPose {
  v1::Vec3 position;
  bool holding = false;
  bool pushing = false;
};

class WorldModel {
 public:
  explicit WorldModel(const WorldModelOptions& options);

  // One camera frame, with the gripper where it was (for occlusion and
  // holding). Frames come in time order; validation is the caller's
  // (raw_validate.h): ids unique, finite values, sizes >= 0.
  void Update(const v1::ObjectDetections& frame, const GripperPose& gripper);
  // No frame this tick: only the gripper moved. Occlusion and holding are
  // re-judged; no object counts a miss.
  void MoveGripper(const GripperPose& gripper);

  // One belief per known object, in the order first seen, written to
  // out->objects (replacing them). Unknown segments are not objects of the
  // observation; segments() lists them.
  void Beliefs(v1::ManipulationObservation* out) const;
  // Unknown segments currently believed in the scene: their positions
  // (rounded to quantum_m).
  std::vector<v1::Vec3> segments() const;
  // The id of the object believed held, or empty.
  std::string held() const;
  // Detections of new objects or segments dropped because max_tracks were
  // tracked.
  uint64_t dropped() const { return dropped_; }

 private:
  struct P {
    double x = 0, y = 0, z = 0;
  };
  struct Track {
    std::string id;
    std::string type;
    P size;
    v1::Existence existence = v1::EXISTENCE_YES;
    P pos;        // believed (reported) centre
    P occlusion;  // where it is taken to be for occlusion (follows a grip)
    int misses = 0;
    int sightings = 0;
    bool seen = false;  // detected in the current frame
    int on = -1;        // index of the support track, -1: the table
  };
  bool Occluded(const Track& t, const P& gripper) const;
  bool InOcclusionBox(const Track& t, const P& gripper) const;
  void FollowGripper(const GripperPose& gripper);
  void Smooth(const v1::ObjectDetection& d, bool take, Track* t) const;
  void UpdateRelation(int i);
  void UpdateSegments(const v1::ObjectDetections& frame, const P& gripper);

  WorldModelOptions options_;
  P camera_;
  std::vector<Track> objects_;
  std::vector<Track> segments_;
  int held_ = -1;  // index into objects_
  P grip_offset_;  // held object's centre minus the gripper at the grasp
  bool has_gripper_ = false;
  P gripper_;  // where the gripper was at the last update
  uint64_t dropped_ = 0;
};

}  // namespace wentwrong::fusion
