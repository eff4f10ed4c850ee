// Expectation rules on the outcomes of actions, checked on the fused
// manipulation stream: what must hold once an action has done its work.
//   - after pick-up (from its lift phase on, and while the object is
//     carried), the gripper is closed and holds force;
//   - after put-down-on, the target rests on its support;
//   - an object the arm is not handling (grasping, holding, putting down,
//     pushing) does not move from where it came to rest.
// Each instance of a rule (a hold, a placement, an object) fires at most
// once per episode. See docs/detection.md.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>

#include "wentwrong/v1/observation.pb.h"

namespace wentwrong::detect {

struct ExpectationOptions {
  // Normalised grip force (0..100) below which a held object is lost.
  double min_hold_force = 5.0;
  // Consecutive steps a rule must be violated before it fires (>= 1), so
  // that one noisy reading does not.
  int persistence = 3;
  // Metres an object the arm is not handling may move from where it came to
  // rest (as the world model believes it) before it counts as moved.
  double max_untouched_motion_m = 0.03;
};

struct Violation {
  uint32_t step = 0;  // the step at which the rule fired
  double t = 0;
  // "hold_after_pick_up", "on_support_after_put_down_on", "untouched_moved"
  std::string rule;
  std::string object;  // the object concerned
  std::string reason;  // for people: "block_a: grip force 0.0 after pick-up"
};

// Per-episode rule state. Not thread-safe; one per episode.
class ExpectationMonitor {
 public:
  explicit ExpectationMonitor(const ExpectationOptions& options = {});
  ~ExpectationMonitor();
  ExpectationMonitor(ExpectationMonitor&&) noexcept;
  ExpectationMonitor& operator=(ExpectationMonitor&&) noexcept;

  // Consumes the fused observation of step `step` with `action` running
  // (the observation's own action, or the plan's when it has none).
  // Returns the first violation when a rule fires at this step. O(number
  // of objects) per step.
  std::optional<Violation> Step(uint32_t step,
                                const v1::ManipulationObservation& obs,
                                double t, const v1::ActionState& action);

 private:
  struct State;
  ExpectationOptions options_;
  std::unique_ptr<State> state_;  // private members may change freely
};

}  // namespace wentwrong::detect
