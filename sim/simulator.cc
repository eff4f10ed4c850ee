// SimulateDataset: the data set's composition, one random stream per
// episode, episodes simulated in parallel.
#include "sim/simulator.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <thread>

#include "absl/strings/ascii.h"
#include "absl/strings/str_format.h"
#include "engine/core/status_macros.h"

namespace wentwrong::sim {
namespace {

struct Job {
  Scenario scenario;
  Cause cause;
  bool offset_tower;
};

absl::Status Check(bool ok, const char* what) {
  return ok ? absl::OkStatus()
            : absl::InvalidArgumentError(
                  absl::StrFormat("simulator option %s is out of range", what));
}

std::vector<Job> Jobs(const SimulationPlan& plan) {
  static const Scenario kScenarios[] = {Scenario::kPush, Scenario::kPick,
                                        Scenario::kTower};
  std::vector<Job> jobs;
  for (int i = 0; i < plan.dis; ++i) {
    jobs.push_back({kScenarios[i % 3], Cause::kDis, false});
  }
  const int unb = static_cast<int>(std::lround(plan.unb_fraction * plan.tower));
  for (int i = 0; i < plan.tower; ++i) {
    jobs.push_back(
        {Scenario::kTower, i < unb ? Cause::kUnb : Cause::kSafe, i >= unb});
  }
  for (int i = 0; i < plan.loc; ++i) {
    jobs.push_back({kScenarios[i % 3], Cause::kLoc, false});
  }
  for (int i = 0; i < plan.safe_per_scenario; ++i) {
    for (Scenario s : plan.safe_scenarios) {
      jobs.push_back({s, Cause::kSafe, false});
    }
  }
  // Last, so that a plan without SLIP shuffles and seeds as before.
  for (int i = 0; i < plan.slip; ++i) {
    jobs.push_back(
        {i % 2 == 0 ? Scenario::kPick : Scenario::kTower, Cause::kSlip, false});
  }
  return jobs;
}

}  // namespace

absl::StatusOr<Scenario> ParseScenario(const std::string& name) {
  for (Scenario s : {Scenario::kPush, Scenario::kPick, Scenario::kTower}) {
    if (name == ScenarioName(s)) return s;
  }
  return absl::InvalidArgumentError(absl::StrFormat(
      "unknown scenario \"%s\" (want push, pick or tower)", name));
}

absl::Status ValidateOptions(const SimulatorOptions& o) {
  const EpisodeOptions& e = o.episode;
  WW_RETURN_IF_ERROR(Check(o.threads >= 1, "threads"));
  WW_RETURN_IF_ERROR(Check(e.max_steps >= 10, "episode.max_steps"));
  WW_RETURN_IF_ERROR(
      Check(e.idle_min_steps >= 0 && e.idle_max_steps >= e.idle_min_steps,
            "episode.idle_*_steps"));
  WW_RETURN_IF_ERROR(
      Check(e.end_min_steps >= 0 && e.end_max_steps >= e.end_min_steps,
            "episode.end_*_steps"));
  WW_RETURN_IF_ERROR(
      Check(e.notice_min_steps >= 0 && e.notice_max_steps >= e.notice_min_steps,
            "episode.notice_*_steps"));
  WW_RETURN_IF_ERROR(Check(
      o.world.block_size_m > 0.0 && o.world.block_size_m <= o.arm.max_opening_m,
      "world.block_size_m"));
  WW_RETURN_IF_ERROR(Check(o.world.min_household >= 0 &&
                               o.world.max_household <= 4 &&
                               o.world.max_household >= o.world.min_household,
                           "world.*_household"));
  WW_RETURN_IF_ERROR(
      Check(o.arm.speed_m_per_s > 0.0 && o.arm.slow_speed_m_per_s > 0.0 &&
                o.arm.speed_jitter >= 0.0 && o.arm.speed_jitter < 1.0,
            "arm speeds"));
  WW_RETURN_IF_ERROR(
      Check(o.sensors.vision.misses_to_no >= 1, "sensors.vision.misses_to_no"));
  WW_RETURN_IF_ERROR(Check(o.intervention.hand_speed_min_m_per_s > 0.0 &&
                               o.intervention.hand_speed_max_m_per_s >=
                                   o.intervention.hand_speed_min_m_per_s,
                           "intervention.hand_speed_*"));
  const InterventionOptions& h = o.intervention;
  WW_RETURN_IF_ERROR(Check(h.slip_min_delay_steps >= 0 &&
                               h.slip_max_delay_steps >= h.slip_min_delay_steps,
                           "intervention.slip_*_delay_steps"));
  WW_RETURN_IF_ERROR(Check(h.slip_fall_min_steps >= 1 &&
                               h.slip_fall_max_steps >= h.slip_fall_min_steps,
                           "intervention.slip_fall_*_steps"));
  WW_RETURN_IF_ERROR(
      Check(h.slip_scatter_m >= 0.0, "intervention.slip_scatter_m"));
  return absl::OkStatus();
}

v1::DatasetInfo SimulatedDatasetInfo(const std::string& name,
                                     const std::string& source, bool slip) {
  v1::DatasetInfo info;
  info.set_name(name);
  for (Cause c : {Cause::kSafe, Cause::kLoc, Cause::kDis, Cause::kUnb}) {
    info.add_classes(CauseName(c));
  }
  if (slip) info.add_classes(CauseName(Cause::kSlip));
  info.set_observation_kind("manipulation");
  info.set_source(source);
  return info;
}

absl::StatusOr<Dataset> SimulateDataset(const SimulationPlan& plan,
                                        const SimulatorOptions& options,
                                        uint64_t seed) {
  return SimulateDataset(plan, options, seed, nullptr);
}

absl::StatusOr<Dataset> SimulateDataset(const SimulationPlan& plan,
                                        const SimulatorOptions& options,
                                        uint64_t seed,
                                        const EpisodeSink& sink) {
  if (plan.dis < 0 || plan.loc < 0 || plan.tower < 0 ||
      plan.safe_per_scenario < 0 || plan.slip < 0) {
    return absl::InvalidArgumentError(
        "simulation plan: episode counts must not be negative");
  }
  if (!(plan.unb_fraction >= 0.0 && plan.unb_fraction <= 1.0)) {
    return absl::InvalidArgumentError(
        "simulation plan: unb_fraction must lie in [0, 1]");
  }
  WW_RETURN_IF_ERROR(ValidateOptions(options));
  std::vector<Job> jobs = Jobs(plan);
  Rng order(MixSeed(seed, 0));
  for (size_t i = jobs.size(); i > 1; --i) {
    std::swap(jobs[i - 1], jobs[order.UniformInt(0, i - 1)]);
  }
  std::vector<absl::StatusOr<SimulatedEpisode>> results(
      jobs.size(), absl::UnknownError("not simulated"));
  std::atomic<size_t> next{0};
  auto work = [&] {
    for (size_t i = next++; i < jobs.size(); i = next++) {
      const Job& job = jobs[i];
      Rng rng(MixSeed(seed, i + 1));
      absl::StatusOr<EpisodeSpec> spec = SampleEpisode(
          job.scenario, job.cause, job.offset_tower, options.world,
          options.intervention, options.tower, rng);
      if (!spec.ok()) {
        results[i] = spec.status();
        continue;
      }
      const std::string id = absl::StrFormat(
          "ep%03d-%s-%s", i + 1, absl::AsciiStrToLower(CauseName(job.cause)),
          ScenarioName(job.scenario));
      results[i] =
          SimulateEpisode(*spec, options, MixSeed(MixSeed(seed, i + 1), 1), id);
      if (results[i].ok()) {
        if (sink) {
          absl::Status handed = sink(*results[i]);
          if (!handed.ok()) results[i] = std::move(handed);
        }
        // Only the episode is kept: the ground truth would hold memory
        // for the whole run.
        if (results[i].ok()) results[i]->raw_truth = {};
      }
    }
  };
  const int threads =
      std::min<int>(options.threads, std::max<size_t>(1, jobs.size()));
  std::vector<std::thread> pool;
  for (int t = 1; t < threads; ++t) pool.emplace_back(work);
  work();
  for (std::thread& t : pool) t.join();

  Dataset dataset;
  dataset.info = SimulatedDatasetInfo(plan.name, plan.source, plan.slip > 0);
  for (absl::StatusOr<SimulatedEpisode>& r : results) {
    if (!r.ok()) return r.status();
    dataset.episodes.push_back(std::move(r->episode));
  }
  return dataset;
}

}  // namespace wentwrong::sim
