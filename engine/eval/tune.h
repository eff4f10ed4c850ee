// --tune: each engine's hyper-parameters chosen by inner validation on the
// training episodes only, from a small documented grid (docs/evaluation.md,
// "Tuning"). The same inner folds weight the engines in the consensus.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "engine/data/dataset.h"
#include "engine/eval/metrics.h"
#include "engine/eval/split.h"
#include "engine/identify/registry.h"
#include "engine/identify/vote.h"

namespace wentwrong::eval {

// The grid --tune searches for `engine` (a registry name), the engine's
// defaults first (an empty map). Every point changes one setting from the
// defaults, each for a reason docs/evaluation.md gives, so that the grid
// stays a handful of trainings.
std::vector<ParamMap> TuneGrid(const std::string& engine);

// `grid` with `fixed` (the user's --param values) applied over every point;
// points that become equal are kept once, in order.
std::vector<ParamMap> FixParams(const std::vector<ParamMap>& grid,
                                const ParamMap& fixed);

// "key=value,key=value" (sorted by key); "defaults" for an empty map.
std::string FormatParams(const ParamMap& params);

// Inner folds of `train` (data set indices): `folds` random subsets
// stratified by cause, each holding out 1/folds of the episodes, seeded by
// `seed`. Every index of a fold is one of `train`.
[[nodiscard]] absl::StatusOr<std::vector<Split>> InnerSplits(
    const Dataset& dataset, const std::vector<int>& train, int folds,
    uint64_t seed, bool stratify);

// How a grid point did on the inner folds.
struct GridScore {
  int64_t right = 0;  // validation episodes whose voted cause was right
  int64_t total = 0;
  double step_f1 = 0;  // macro F-score of the validation steps, pooled
};

// Macro F-score over the classes present in `m` (0 if none is).
double StepMacroF(const ConfusionMatrix& m);

// The index of the best point: most right verdicts (as a fraction), then
// the higher step F-score, then the earlier point (the defaults first).
// Points with total = 0 (not run) are skipped; 0 if none ran.
int ChooseGridPoint(const std::vector<GridScore>& scores);

// What TuneEngine chose.
struct TuneChoice {
  std::vector<ParamMap> grid;     // FixParams(TuneGrid(engine), fixed)
  std::vector<GridScore> scores;  // per grid point (total 0: not run)
  int chosen = 0;
  ParamMap params;  // grid[chosen]
};

struct TuneOptions {
  int folds = 3;  // inner folds (>= 2)
  uint64_t seed = 1;
  bool stratify = true;
  // Whether to search the grid (false: only `fixed`, scored for its
  // consensus weight).
  bool search = true;
  // Seconds the grid points other than the first may take (0: no limit).
  double budget_seconds = 0;
  VoteOptions vote;
};

// Scores every grid point of `engine` by inner validation on
// dataset.episodes[train] (InnerSplits; each inner training seeded with
// options.seed) and chooses one (ChooseGridPoint). The episodes outside
// `train` are never read. Errors name the grid point and fold.
[[nodiscard]] absl::StatusOr<TuneChoice> TuneEngine(
    const Dataset& dataset, const std::vector<int>& train,
    const std::string& engine, const ParamMap& fixed,
    const TuneOptions& options);

}  // namespace wentwrong::eval
