// Scenarios (push, pick, tower) and the causes of their anomalies: what an
// episode is made of before it runs: the table's layout, the plan, the
// intervention of a person (LOC, DIS) or the tower's placements (UNB).
#pragma once

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "sim/actions.h"
#include "sim/random.h"
#include "sim/world.h"

namespace wentwrong::sim {

enum class Scenario { kPush, kPick, kTower };
// Class indices of the data set: SAFE 0, LOC 1, DIS 2, UNB 3, and SLIP 4
// in sets that ask for it (SimulationPlan::slip; the paper's sets do not).
enum class Cause { kSafe = 0, kLoc = 1, kDis = 2, kUnb = 3, kSlip = 4 };

const char* ScenarioName(Scenario scenario);  // "push", "pick", "tower"
// "SAFE", "LOC", "DIS", "UNB", "SLIP".
const char* CauseName(Cause cause);

// A person's interventions; every field has the documented default.
struct InterventionOptions {
  // Hand speed while carrying an object, m/s (uniform per episode).
  double hand_speed_min_m_per_s = 0.15;
  double hand_speed_max_m_per_s = 0.60;
  // How high the hand lifts the object, m (uniform).
  double lift_min_m = 0.04;
  double lift_max_m = 0.12;
  // LOC: how far the object ends up from where it was, m (uniform).
  double loc_min_displacement_m = 0.08;
  double loc_max_displacement_m = 0.25;
  // LOC: chance that the person sets the object down audibly (a drop).
  double loc_drop_sound_prob = 0.30;
  // LOC and DIS in a tower: chance that the hand takes the block the robot
  // has just stacked off the tower (while the arm fetches the third).
  double tower_stacked_prob = 0.25;
  // LOC in a tower otherwise: chance that the moved object is the base
  // (while the arm brings the second block) instead of the next block.
  double tower_loc_support_prob = 0.25;
  // DIS: chance that the object taken is not the action's target.
  double dis_other_object_prob = 0.30;
  // The intervention starts this many steps (uniform 0..max) after its
  // trigger phase begins.
  int max_delay_steps = 12;
  // SLIP (pick and tower): the carried object slips out of the gripper
  // this many steps (uniform) after the lift (pick-up phase 5) begins, at
  // the latest when the next action reaches its phase 3 ...
  int slip_min_delay_steps = 2;
  int slip_max_delay_steps = 20;
  // ... falls to whatever lies below in this many steps (uniform) and
  // lands this far (standard deviation per axis, m) from below the palm.
  int slip_fall_min_steps = 2;
  int slip_fall_max_steps = 4;
  double slip_scatter_m = 0.02;
};

// Tower placements and collapses; every field has the documented default.
struct TowerOptions {
  // Placement error of a "centred" placement, m (normal per axis, clipped
  // at three standard deviations).
  double centred_noise_m = 0.002;
  // Magnitudes of the deliberate offsets of the block placed first (the
  // cause) and of the block placed on it in unbalanced towers, m.
  double unb_first_min_m = 0.014;
  double unb_first_max_m = 0.024;
  double unb_second_min_m = 0.005;
  double unb_second_max_m = 0.022;
  // Chance that an unbalanced tower falls at the first put-down-on (the
  // first block placed beyond its support's half width).
  double unb_first_falls_prob = 0.15;
  double unb_overhang_min_m = 0.026;
  double unb_overhang_max_m = 0.032;
  // Offsets of towers that are built off centre but hold, m.
  double safe_offset_min_m = 0.006;
  double safe_offset_max_m = 0.020;
  // Steps between the release that makes the stack unstable and the start
  // of the collapse (uniform).
  int collapse_min_delay_steps = 1;
  int collapse_max_delay_steps = 12;
  // Steps a falling block takes to land (uniform).
  int fall_min_steps = 3;
  int fall_max_steps = 6;
  // Where a fallen block lands: this far from its support along the lean,
  // plus lateral scatter (standard deviation), m.
  double scatter_min_m = 0.04;
  double scatter_max_m = 0.16;
  double scatter_lateral_m = 0.04;
  // Chance that a fallen block lands hidden behind the clutter, and for how
  // many steps it stays hidden (uniform).
  double hide_prob = 0.30;
  int hide_min_steps = 10;
  int hide_max_steps = 60;
  // Drop sound of a collapse, steps (uniform); of a hard set-down.
  int collapse_sound_min_steps = 3;
  int collapse_sound_max_steps = 6;
  double hard_set_down_prob = 0.12;
  // The top block of a finished tower placed at least settle_min_offset_m
  // off centre slides a little further out as the tower settles, with this
  // chance, 2-6 mm, 3-15 steps after its release, clicking (a sound heard
  // as a drop) with chance settle_sound_prob; never so far that it falls.
  double settle_prob = 0.5;
  double settle_min_offset_m = 0.008;
  double settle_min_m = 0.002;
  double settle_max_m = 0.006;
  int settle_min_delay_steps = 3;
  int settle_max_delay_steps = 15;
  double settle_sound_prob = 0.5;
  // The support may slide when the blocks on it fall: chance and distance
  // (standard deviation per axis), m.
  double base_slide_prob = 0.3;
  double base_slide_m = 0.01;
};

// A person's intervention, fixed before the episode runs.
struct InterventionSpec {
  // kLoc or kDis (a person's hand), kSlip (the gripper loses the object it
  // carries: `object`, between the trigger and the deadline); kSafe: none.
  Cause kind = Cause::kSafe;
  std::string object;
  // Starts delay_steps after the plan's action `trigger_action` enters its
  // phase `trigger_phase`.
  int trigger_action = -1;
  int trigger_phase = 1;
  int delay_steps = 0;
  // Starts at the latest when action `deadline_action` enters phase
  // `deadline_phase` (before the robot grasps or pushes the object); -1:
  // no deadline.
  int deadline_action = -1;
  int deadline_phase = 0;
  Vec3d destination;  // LOC: the new resting centre; DIS: out of view
  double lift_m = 0.08;
  double speed_m_per_s = 0.3;
  bool drop_sound = false;  // LOC: set down audibly
};

struct EpisodeSpec {
  Scenario scenario = Scenario::kPush;
  Cause cause = Cause::kSafe;
  World world;  // the layout at the start
  std::vector<Action> plan;
  InterventionSpec intervention;
  // The plan's put-down-on placements expected to make the tower fall
  // (UNB): index into `plan` of the placement whose offset is the cause.
  int cause_action = -1;
  std::string note;  // what happens, for the manifest
};

// Draws an episode of `scenario` whose anomaly is `cause` (kSafe: none).
// `offset_tower` (tower, kSafe only) builds the tower off centre so that it
// holds. InvalidArgument for a combination that cannot happen (UNB outside
// a tower, SLIP in a push); Internal if no layout fits after many tries.
absl::StatusOr<EpisodeSpec> SampleEpisode(Scenario scenario, Cause cause,
                                          bool offset_tower,
                                          const WorldOptions& world,
                                          const InterventionOptions& hand,
                                          const TowerOptions& tower, Rng& rng);

}  // namespace wentwrong::sim
