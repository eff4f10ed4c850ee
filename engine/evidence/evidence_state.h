// The recorder's private state, shared by evidence.cc (recording) and
// evidence_explain.cc (choosing). Not part of the contract.
#pragma once

#include <array>
#include <cstdint>
#include <deque>
#include <string>
#include <unordered_map>
#include <vector>

#include "engine/evidence/evidence.h"

namespace wentwrong::evidence {

using Point = std::array<double, 3>;

// One thing seen in the stream, with what Explain needs to rank it.
struct Symptom {
  uint64_t id = 0;  // increasing in the order symptoms were added
  v1::Evidence item;
  // The running action acted on the object (target or support): a robot's
  // own doing is weaker evidence than an untouched object's change.
  bool touched = false;
  // Placements: the offset was measured on the support after the release.
  bool measured = false;
  std::string support;  // placements: the object placed on
};

// What the recorder follows of one object.
struct ObjectTrack {
  v1::Existence existence = v1::EXISTENCE_UNSPECIFIED;  // settled YES or NO
  // A change of existence being confirmed: readings of the new value so
  // far, and when it began.
  int change_readings = 0;
  uint32_t change_step = 0;
  double change_t = 0;
  bool change_touched = false;
  std::string change_text;  // " while no action touched it"
  // Steady position: the mean of a run of readings within a tolerance.
  bool has_steady = false;
  Point steady{};
  Point run_first{};
  Point run_sum{};
  int run_length = 0;
  bool moving = false;  // a reading left the steady position
  uint32_t left_step = 0;
  double left_t = 0;
  bool touched = false;  // acted on since the steady position
};

// A put-down-on whose offset is still being measured.
struct PendingPlacement {
  uint64_t symptom_id = 0;  // Symptom.item.step is its release step
  std::string target;
  std::string support;
  double offset_sum = 0;
  int readings = 0;
};

// Everything the recorder keeps (EvidenceRecorder::State is this).
struct RecorderState {
  v1::FeatureSchema schema;
  std::vector<std::string> classes;
  EvidenceOptions options;
  bool generic = false;  // generic/v1 or v2 schema: feature departures

  // Symptoms oldest first (by id).
  std::deque<Symptom> symptoms;
  uint64_t next_id = 0;
  std::vector<v1::Evidence> notes;

  std::unordered_map<std::string, ObjectTrack> objects;
  std::vector<PendingPlacement> placements;
  std::vector<bool> departed;  // generic: per feature

  // The previous step's readings.
  bool any_step = false;
  uint32_t first_step = 0, last_step = 0;
  double first_t = 0, last_t = 0;
  v1::ActionState action;
  v1::SoundClass sound = v1::SOUND_CLASS_UNSPECIFIED;
  v1::GripperState gripper = v1::GRIPPER_STATE_UNSPECIFIED;
  double force = 0;
  double phase_max_force = 0;  // the highest force in the running phase

  // Adds a symptom, dropping the oldest non-placement one when full.
  // Returns its id.
  uint64_t Add(Symptom symptom);
  // The symptom with `id`, or null once it was dropped.
  Symptom* Find(uint64_t id);
  // The time of step `step`, interpolated between the steps whose times
  // the recorder kept (the first, the last and every symptom's).
  double TimeOf(int step) const;
};

struct EvidenceRecorder::State : RecorderState {};

// "12.3" (seconds or centimetres, one decimal).
std::string OneDecimal(double v);
// "pick_up" for ACTION_TYPE_PICK_UP.
std::string ActionName(v1::ActionType type);

}  // namespace wentwrong::evidence
