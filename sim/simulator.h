// The episode simulator: the paper's table-top world, its three scenarios
// and three anomaly causes, and the robot's sensors, producing data sets in
// the project's format (engine/data/dataset.h). Deterministic for a seed,
// whatever the thread count. docs/simulator.md describes every model.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "engine/data/dataset.h"
#include "sim/actions.h"
#include "sim/raw_streams.h"
#include "sim/scenario.h"
#include "sim/sensors.h"
#include "sim/world.h"

namespace wentwrong::sim {

// How an episode begins and ends; every field has the documented default.
struct EpisodeOptions {
  // The robot looks at the scene this many steps before the plan starts.
  int idle_min_steps = 5;
  int idle_max_steps = 20;
  // Steps it stays still at home after the plan ends (or after stopping).
  int end_min_steps = 3;
  int end_max_steps = 10;
  // Steps from the anomaly being complete (the object set down or out of
  // view, the fallen blocks landed) to the robot stopping its plan and
  // going home (uniform).
  int notice_min_steps = 5;
  int notice_max_steps = 25;
  // Hard cap on an episode's length, steps (10 Hz).
  int max_steps = 600;
};

struct SimulatorOptions {
  WorldOptions world;
  ArmOptions arm;
  SensorOptions sensors;
  InterventionOptions intervention;
  TowerOptions tower;
  EpisodeOptions episode;
  // Threads simulating episodes in parallel (the result does not depend on
  // it). Default 1.
  int threads = 1;
};

// The scenario named "push", "pick" or "tower"; InvalidArgument otherwise.
[[nodiscard]] absl::StatusOr<Scenario> ParseScenario(const std::string& name);

// InvalidArgument naming the first option out of its range.
[[nodiscard]] absl::Status ValidateOptions(const SimulatorOptions& options);

// What a data set is made of. The defaults mirror the paper's 120 episodes.
struct SimulationPlan {
  // DIS and LOC episodes, spread evenly over push, pick and tower.
  int dis = 49;
  int loc = 32;
  // Tower episodes: round(unb_fraction * tower) collapse (UNB); the rest are
  // built off centre and hold (SAFE).
  int tower = 39;
  double unb_fraction = 2.0 / 3.0;
  // SLIP episodes (the carried object slips out of the gripper), spread
  // evenly over pick and tower. Opt-in: with 0 the set's classes are the
  // paper's four and the set is what it was before SLIP existed; with more
  // the classes end with SLIP.
  int slip = 0;
  // Purely safe episodes added per scenario of safe_scenarios.
  int safe_per_scenario = 0;
  std::vector<Scenario> safe_scenarios = {Scenario::kPush, Scenario::kPick,
                                          Scenario::kTower};
  // DatasetInfo.name and .source.
  std::string name = "simulated";
  std::string source = "wentwrong simulate";
};

// One simulated episode with the ground truth behind its observations.
struct SimulatedEpisode {
  Episode episode;
  // Per step: the true gripper position, and per object (in observation
  // order) whether it is in the scene and whether the arm occludes it.
  std::vector<Vec3d> gripper;
  std::vector<std::vector<bool>> present;
  std::vector<std::vector<bool>> occluded;
  std::string intervened_object;  // LOC/DIS: the object the hand moved
  int collapse_step = -1;         // UNB: first step of the collapse
  // Per step, what the raw sensor streams are made from (MakeRawStreams).
  // Recording it draws nothing from the episode's random stream.
  std::vector<RawStepTruth> raw_truth;
  // The random stream the episode was simulated with (SimulateEpisode's
  // `seed`); MakeRawStreams takes it for the raw streams' own streams.
  uint64_t seed = 0;
};

// Runs `spec` with its own random stream `seed`. The episode's info has id
// `id`, the scenario, the cause, onset_t/onset_step (the first step of the
// anomaly), cause_step (UNB: the release step of the placement whose offset
// made the tower fall), steps and a note. Internal if the physics does not
// produce the spec's cause (a bug).
[[nodiscard]] absl::StatusOr<SimulatedEpisode> SimulateEpisode(
    const EpisodeSpec& spec, const SimulatorOptions& options, uint64_t seed,
    const std::string& id);

// The data set info every simulated set shares: classes SAFE, LOC, DIS,
// UNB (and SLIP when `slip`) and observation kind "manipulation".
v1::DatasetInfo SimulatedDatasetInfo(const std::string& name,
                                     const std::string& source,
                                     bool slip = false);

// Simulates the episodes of `plan` (in a seeded shuffled order). Episode i
// draws from MixSeed(seed, i + 1) only. InvalidArgument for a negative count
// or an invalid option.
[[nodiscard]] absl::StatusOr<Dataset> SimulateDataset(
    const SimulationPlan& plan, const SimulatorOptions& options, uint64_t seed);

// Called with every episode of a data set as soon as it is simulated, on
// the thread that simulated it (several at once when options.threads > 1,
// in no set order): it must be thread-safe.
using EpisodeSink = std::function<absl::Status(const SimulatedEpisode&)>;

// As above, also handing every episode, with its ground truth, to `sink`
// (e.g. to write its raw streams). The data set is the same as without a
// sink. Returns the error of the first episode (in the set's order) whose
// simulation or sink failed; the other episodes are still simulated and
// handed over.
[[nodiscard]] absl::StatusOr<Dataset> SimulateDataset(
    const SimulationPlan& plan, const SimulatorOptions& options, uint64_t seed,
    const EpisodeSink& sink);

}  // namespace wentwrong::sim
