// Evidence: the symptoms behind a verdict, read from the fused stream. The
// recorder watches every accepted observation and keeps a bounded list of
// symptoms (an object vanishing or appearing, a drop sound, an object
// moving, the grip changing, a placement and its offset); Explain picks
// those that support a cause near its onset, e.g.
//   "milk_bottle: existence yes→no at 12.3 s while no action touched it"
//   "drop sound at 20.1 s"
//   "block_c moved 8.2 cm at 20.2 s"
// and for UNB the earlier placement whose offset made the tower fall (the
// paper's "which time step went wrong"). See docs/evidence.md.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "wentwrong/v1/model.pb.h"
#include "wentwrong/v1/observation.pb.h"
#include "wentwrong/v1/service.pb.h"

namespace wentwrong::evidence {

struct EvidenceOptions {
  // Most symptoms kept per episode; when full, the oldest non-placement
  // symptom is dropped (placements are few and UNB needs them). >= 1.
  size_t max_symptoms = 512;
  // Most evidence items Explain returns.
  size_t max_items = 8;
  // Metres an object must move between two steady positions to count.
  double min_displacement_m = 0.03;
  // Seconds before and after the onset in which symptoms support it.
  double window_before_s = 3.0;
  double window_after_s = 3.0;
  // Generic data: a feature departs when |scaled value| exceeds this.
  double feature_departure = 4.0;
  // Normalised grip force (0..100) below which the gripper holds nothing
  // (a grasp or push on nothing, a held object lost).
  double min_hold_force = 5.0;
  // Most objects whose state the recorder follows; further ids are ignored.
  size_t max_objects = 256;
};

// Per-episode recorder. Not thread-safe; one per episode. Memory is bounded
// by options.max_symptoms whatever the episode's length.
class EvidenceRecorder {
 public:
  // `schema` and `classes` are the model set's (for generic features and
  // cause names: "DIS", "LOC", "UNB" select their kind of symptom; other
  // causes get every symptom near the onset).
  EvidenceRecorder(const v1::FeatureSchema& schema,
                   std::vector<std::string> classes,
                   const EvidenceOptions& options = {});
  ~EvidenceRecorder();
  EvidenceRecorder(EvidenceRecorder&&) noexcept;
  EvidenceRecorder& operator=(EvidenceRecorder&&) noexcept;

  // Consumes the accepted observation of step `step`, its scaled feature
  // vector `x` (schema size), and the action running. O(objects) per step.
  void Observe(uint32_t step, const v1::Observation& observation,
               const float* x, const v1::ActionState& action);

  // Adds an item that another component found (the detector's firing, an
  // expectation violation, the robot's flag); it is always reported.
  void Note(const v1::Evidence& item);

  // The evidence for `cause` (a class name, or "UNKNOWN") whose onset is at
  // `onset_step` (-1: none; then the symptoms of the whole episode, newest
  // last), at most max_items, ordered by time. Noted items come first.
  std::vector<v1::Evidence> Explain(const std::string& cause,
                                    int onset_step) const;

 private:
  struct State;  // private members may change freely
  std::unique_ptr<State> state_;
};

}  // namespace wentwrong::evidence
