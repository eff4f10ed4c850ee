// wentwrong simulate: makes a data set of simulated manipulation episodes.
#include <cstdio>
#include <map>
#include <string>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "clients/cli/commands.h"
#include "common/flags.h"
#include "engine/data/dataset.h"
#include "engine/data/raw_stream.h"
#include "sim/raw_streams.h"
#include "sim/simulator.h"

namespace wentwrong::cli {
namespace {

// The command line that remakes the set, without the flags that do not
// change it (the output folder, the thread count, --raw).
std::string Source(const Args& args) {
  std::vector<std::string> kept;
  for (size_t i = 0; i < args.size(); ++i) {
    if (args[i] == "--raw" || args[i].rfind("--raw=", 0) == 0) continue;
    if (args[i] == "--out" || args[i] == "--threads") {
      ++i;
      continue;
    }
    if (args[i].rfind("--out=", 0) == 0 ||
        args[i].rfind("--threads=", 0) == 0) {
      continue;
    }
    kept.push_back(args[i]);
  }
  return absl::StrCat("wentwrong simulate", kept.empty() ? "" : " ",
                      absl::StrJoin(kept, " "));
}

// "push,pick" -> the scenarios; InvalidArgument naming an unknown one.
absl::StatusOr<std::vector<sim::Scenario>> ParseScenarios(
    const std::string& list) {
  std::vector<sim::Scenario> scenarios;
  for (absl::string_view name : absl::StrSplit(list, ',')) {
    absl::StatusOr<sim::Scenario> s = sim::ParseScenario(std::string(name));
    if (!s.ok()) return s.status();
    scenarios.push_back(*s);
  }
  return scenarios;
}

// "120 episodes (SAFE 13, LOC 32, DIS 49, UNB 26; 28706 steps)".
std::string Summary(const Dataset& dataset) {
  std::map<std::string, int> causes;
  size_t steps = 0;
  for (const Episode& e : dataset.episodes) {
    ++causes[e.info.cause()];
    steps += e.steps.size();
  }
  std::vector<std::string> parts;
  for (const std::string& c : dataset.info.classes()) {
    parts.push_back(absl::StrCat(c, " ", causes[c]));
  }
  return absl::StrCat(dataset.episodes.size(), " episodes (",
                      absl::StrJoin(parts, ", "), "; ", steps, " steps)");
}

}  // namespace

int RunSimulate(const Args& args) {
  sim::SimulationPlan plan;
  sim::SimulatorOptions options;
  std::string out;
  int64_t seed = 1;
  int64_t dis = plan.dis;
  int64_t loc = plan.loc;
  int64_t tower = plan.tower;
  int64_t safe = plan.safe_per_scenario;
  int64_t threads = options.threads;
  int64_t max_steps = options.episode.max_steps;
  FlagSet flags("wentwrong simulate --out DIR [--seed N] [flags]");
  flags.AddString("out", &out, "folder to write the data set to");
  flags.AddInt("seed", &seed, "random seed; the same seed makes the same set");
  flags.AddInt("episodes-dis", &dis,
               "DIS episodes (object taken away), over push, pick and tower");
  flags.AddInt("episodes-loc", &loc,
               "LOC episodes (target moved), over push, pick and tower");
  flags.AddInt("episodes-tower", &tower,
               "tower episodes with offset placements (UNB or holding)");
  flags.AddDouble("unb-fraction", &plan.unb_fraction,
                  "share of the tower episodes that collapse (UNB)");
  flags.AddInt("safe", &safe, "purely safe episodes added per scenario");
  int64_t slip = plan.slip;
  flags.AddInt("episodes-slip", &slip,
               "SLIP episodes (the carried object slips out of the gripper), "
               "over pick and tower; a new class the paper's sets lack, so "
               "0 (the default) leaves the set as it was");
  std::string safe_scenarios = "push,pick,tower";
  flags.AddString("safe-scenarios", &safe_scenarios,
                  "the scenarios --safe adds episodes of (comma-separated)");
  flags.AddString("name", &plan.name, "data set name (dataset.json)");
  flags.AddInt("max-steps", &max_steps, "longest episode, steps (10 Hz)");
  flags.AddInt("threads", &threads,
               "threads simulating in parallel (same result for any count)");
  bool raw = false;
  flags.AddBool("raw", &raw,
                "also write every episode's raw sensor streams to "
                "raw/<id>.rawpb (the data set itself is the same)");
  flags.Require("out");
  const absl::Status parsed = flags.Parse(args);
  if (flags.help_requested()) {
    std::printf("%s", flags.Usage().c_str());
    return 0;
  }
  if (!parsed.ok()) {
    std::fprintf(stderr, "wentwrong simulate: %s\n\n%s",
                 std::string(parsed.message()).c_str(), flags.Usage().c_str());
    return 2;
  }
  plan.dis = static_cast<int>(dis);
  plan.loc = static_cast<int>(loc);
  plan.tower = static_cast<int>(tower);
  plan.safe_per_scenario = static_cast<int>(safe);
  plan.slip = static_cast<int>(slip);
  plan.source = Source(args);
  absl::StatusOr<std::vector<sim::Scenario>> scenarios =
      ParseScenarios(safe_scenarios);
  if (!scenarios.ok()) {
    std::fprintf(stderr, "wentwrong simulate: --safe-scenarios: %s\n",
                 std::string(scenarios.status().message()).c_str());
    return 2;
  }
  plan.safe_scenarios = *std::move(scenarios);
  options.threads = static_cast<int>(threads);
  options.episode.max_steps = static_cast<int>(max_steps);

  // Each episode's raw streams are written as soon as it is simulated, so
  // that they are never all in memory at once.
  sim::EpisodeSink write_raw = nullptr;
  if (raw) {
    write_raw = [&out](const sim::SimulatedEpisode& e) {
      return WriteRawStream(
          RawStreamPath(out, e.episode.info.id()),
          sim::MakeRawStreams(e.raw_truth, sim::RawStreamOptions(), e.seed));
    };
  }
  absl::StatusOr<Dataset> dataset = sim::SimulateDataset(
      plan, options, static_cast<uint64_t>(seed), write_raw);
  if (!dataset.ok()) {
    std::fprintf(stderr, "wentwrong simulate: %s\n",
                 std::string(dataset.status().message()).c_str());
    return 1;
  }
  const absl::Status written = WriteDataset(*dataset, out);
  if (!written.ok()) {
    std::fprintf(stderr, "wentwrong simulate: %s\n",
                 std::string(written.message()).c_str());
    return 1;
  }
  std::printf("wrote %s to %s%s\n", Summary(*dataset).c_str(), out.c_str(),
              raw ? ", raw streams in raw/" : "");
  return 0;
}

}  // namespace wentwrong::cli
