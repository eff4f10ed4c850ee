// The robot's six actions, their phases and the arm that executes them.
// Each phase moves the gripper along a straight line (with a smooth speed
// profile) or holds it still, and may open or close the fingers; grasping
// and releasing happen when the phase that does them begins.
#pragma once

#include <map>
#include <string>
#include <vector>

#include "sim/random.h"
#include "sim/world.h"
#include "wentwrong/v1/observation.pb.h"

namespace wentwrong::sim {

// One step of a plan.
struct Action {
  v1::ActionType type = v1::ACTION_TYPE_UNSPECIFIED;
  std::string target;     // object acted on; empty for move-to-location
  std::string support;    // put-down-on: the object put down on
  Vec3d dest;             // move-to-location: gripper goal; put-down: centre xy
  Vec3d axis;             // push: unit direction in the table plane
  double distance = 0.0;  // push: how far, m
  Vec3d offset;  // put-down-on: intended centre minus the support's centre
};

// Phases per action, as in the paper (pick-up 5, push 6, put-down 6,
// put-down-on 6, move-towards-object 5, move-to-location 5).
int PhaseCount(v1::ActionType type);
// A short name of each phase (1-based), for docs and notes.
const char* PhaseName(v1::ActionType type, int phase);

// How the arm moves; every field has the documented default.
struct ArmOptions {
  // Free-space gripper speed, m/s.
  double speed_m_per_s = 0.20;
  // Speed of descents, lifts, retracts and pushes, m/s.
  double slow_speed_m_per_s = 0.06;
  // Each action's speeds are scaled by a factor drawn in [1-j, 1+j].
  double speed_jitter = 0.25;
  // Phases without motion last this many steps (uniform).
  int still_min_steps = 2;
  int still_max_steps = 5;
  // Phases that open or close the fingers last this many steps.
  int gripper_min_steps = 3;
  int gripper_max_steps = 6;
  // Gripper height over an object's top when moving towards it, m.
  double hover_m = 0.10;
  // Height gained when lifting an object, m.
  double lift_m = 0.12;
  // Laser (palm) to the top of a grasped object, m.
  double palm_clearance_m = 0.01;
  // Finger length below the palm, m (contact height when pushing).
  double finger_length_m = 0.04;
  // A grasp closes on an object whose centre is within this horizontal
  // distance of the gripper, m.
  double grasp_tolerance_m = 0.025;
  // Gap between the fingers and the object before a push, m.
  double push_standoff_m = 0.04;
  // Full finger opening (the paper's 8 cm range), m.
  double max_opening_m = 0.08;
  // Finger travel per step, in 0..100 units.
  double finger_rate_per_step = 30.0;
  // Grip force: base plus per kg of the held object, N (capped at 35 N).
  double grip_force_base_n = 12.0;
  double grip_force_per_kg_n = 30.0;
  // Contact force while pushing an object, N.
  double push_force_n = 6.0;
};

// What the arm did during one step.
struct ArmEvents {
  int grasped = -1;            // object grasped this step, or -1
  bool grasp_missed = false;   // the fingers closed on nothing
  int released = -1;           // object let go this step, or -1
  int released_on = -1;        // what it came to rest on (-1: the table)
  double drop_height_m = 0.0;  // how far it fell when released
  double moved_m = 0.0;        // gripper travel this step
  bool fingers_moving = false;
  bool pushing = false;  // fingers pushing an object
};

// Executes a plan on a World, one 0.1 s step at a time. The robot acts on
// the scene as it knew it when the plan started (its map), updated only by
// its own actions: if someone moves an object, the arm still goes to where
// the object was.
class Executor {
 public:
  Executor(std::vector<Action> plan, const ArmOptions& options,
           const World& initial);

  // Advances the arm by one step and applies its effects to `world`
  // (held objects follow the gripper, pushes move objects).
  ArmEvents Step(World& world, Rng& rng);

  // Abandons the rest of the plan: from the next step the arm goes to
  // `home` (a move-to-location) and the plan ends there.
  void Abort(Vec3d home);

  bool done() const { return index_ >= static_cast<int>(plan_.size()); }
  // Index of the running action in the plan (plan size when done).
  int action_index() const { return index_; }
  // 1-based phase of the running action; 0 before the first step and when
  // done. Steps spent in the current phase so far.
  int phase() const { return phase_; }
  int steps_in_phase() const { return step_in_phase_; }
  const std::vector<Action>& plan() const { return plan_; }
  // The action and phase in effect during the last step.
  v1::ActionState State() const;

 private:
  // Where the gripper goes in the phase that begins, how fast (0: it stays
  // still) and what the fingers do (+1 open, -1 close, 0 keep).
  struct Motion {
    Vec3d to;
    double speed = 0.0;
    int finger = 0;
  };
  Motion PlanMove(const World& world) const;
  Motion PlanPick(World& world, ArmEvents& events);
  Motion PlanPut(World& world, ArmEvents& events);
  Motion PlanPush(const World& world);
  void BeginPhase(World& world, Rng& rng, ArmEvents& events);
  bool NextPhase(World& world, Rng& rng, ArmEvents& events);
  void PushContacts(World& world, ArmEvents& events) const;
  void UpdateFingers(World& world, ArmEvents& events) const;
  void Grasp(World& world, ArmEvents& events);
  void Release(World& world, ArmEvents& events);
  Vec3d MapPos(const std::string& id) const;
  double Height(const World& world, const std::string& id) const;
  int StillSteps(Rng& rng) const;
  int MoveSteps(Vec3d from, Vec3d to, double speed) const;

  std::vector<Action> plan_;
  const ArmOptions options_;
  std::map<std::string, Vec3d> map_;
  int index_ = 0;
  int phase_ = 0;
  int step_in_phase_ = 0;
  int phase_steps_ = 0;
  double speed_factor_ = 1.0;
  Vec3d from_;
  Vec3d to_;
  int finger_cmd_ = 0;  // +1 open, -1 close, 0 keep
  bool aborting_ = false;
  Vec3d abort_home_;
};

}  // namespace wentwrong::sim
