// The paper's evaluation protocol: N random splits; on each, every engine is
// trained on the training episodes and labels the test episodes; per-class
// step scores, step and case confusion matrices and case accuracies are
// summarised over the splits.
#pragma once

#include <functional>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "engine/data/dataset.h"
#include "engine/eval/baseline.h"
#include "engine/eval/detection.h"
#include "engine/eval/split.h"
#include "engine/eval/summary.h"
#include "engine/identify/consensus.h"
#include "engine/identify/registry.h"
#include "engine/identify/verdict.h"

namespace wentwrong::eval {

// Reported when a (split, engine) job finishes.
struct EvalProgress {
  int done = 0;   // jobs finished so far
  int total = 0;  // splits x engines
  int split = 0;  // 0-based
  std::string engine;
  double train_seconds = 0;
  double elapsed_seconds = 0;
  double remaining_seconds = 0;  // estimate
};

struct EvalOptions {
  // The splits (default: 10 stratified 80/20 splits, seed 1).
  SplitOptions split;
  // Registry names of the engines to evaluate (default: none; required).
  std::vector<std::string> engines;
  // Hyper-parameters per engine, as train::ResolveParams gives them
  // (default: none, every engine's defaults).
  std::map<std::string, ParamMap> params;
  // Jobs (one engine on one split) run at once (default 2, >= 1). Each job
  // trains with one thread and a seed that depends only on the split
  // (split.seed + split index), so the results do not depend on `threads`.
  int threads = 2;
  // How a labelled test episode becomes an engine's case verdict
  // (verdict.vote), and how the engines' verdicts and the detection become
  // the episode's end-to-end answer, as wentwrongd makes it (default:
  // wentwrongd's defaults).
  VerdictOptions verdict;
  // Detection: on every split the nominal detector is trained on the
  // training episodes (seed split.seed + split index) and scored with the
  // expectation rules on the test episodes (default: on, default options).
  DetectionOptions detection;
  // Inner validation for the consensus weights: on every split each engine
  // is also trained on `inner_folds` random (stratified) subsets of the
  // training episodes holding out 1/inner_folds of them, and its episode
  // verdicts on the held-out ones give its weight (ConsensusWeight over all
  // folds). Test episodes are never seen. Default 3; 0: no inner
  // validation, the consensus is the plain majority.
  int inner_folds = 3;
  // --tune: each engine's parameters chosen on every split by the inner
  // folds from its grid (TuneGrid, under `params`), by the episode accuracy
  // on the held-out inner episodes (default off: `params` as given).
  bool tune = false;
  // Wall time the inner trainings of grid points other than the defaults
  // may take, seconds; past it they are skipped (0, default: no limit).
  // A limit makes the choice depend on the machine's speed.
  double tune_budget_seconds = 0;
  // The consensus of the engines, reported as an engine named "consensus"
  // when two or more engines are evaluated (default: weighted).
  ConsensusOptions consensus;
  // The off-the-shelf episode classifiers trained and scored on the same
  // splits (default: on).
  BaselineOptions baseline;
  // Keep every split's trained bundles in the report (the engines' in
  // EngineSummary::splits[s].bundle, the detector's in
  // EvalReport::detector_bundles), so that the models the figures were
  // measured on can be served (default false).
  bool keep_bundles = false;
  // Called after every job, one call at a time; may be empty.
  std::function<void(const EvalProgress&)> progress;
};

// Runs the protocol on `dataset`. InvalidArgument for bad options (no
// engine, threads < 1, bad splits) or data; otherwise the first error of a
// job in (split, engine) order, prefixed with the split and engine.
[[nodiscard]] absl::StatusOr<EvalReport> RunEvaluation(
    const Dataset& dataset, const EvalOptions& options);

// What `engine` does on the `test` episodes, given the encoded test
// sequences: step confusion, case confusion over the anomalous episodes
// (gold cause from the manifest) and over every episode, and per episode its
// verdict at End and, where detection_steps (one per test episode, or null)
// has a step d, its verdict on steps 0 … d. Exposed for tests.
[[nodiscard]] absl::StatusOr<SplitOutcome> ScoreOnTest(
    const Engine& engine, const Dataset& dataset, const std::vector<int>& test,
    const std::vector<LabelledSequence>& sequences, const VoteOptions& vote,
    const std::vector<std::optional<int>>* detection_steps = nullptr);

// The gold cause of an episode: its manifest cause, or, when that is not a
// class, the majority of `gold`, its step labels.
int GoldCause(const Dataset& dataset, const Episode& episode,
              const Labels& gold, int num_classes);

// The end-to-end answers of the test episodes of every split: the engines'
// verdicts (engines[e].splits[s].verdicts) and the detection steps
// (detections[s][i].first_step; empty `detections`: no detector) made into
// the episode's answer by DecideAnswer with `options`.
[[nodiscard]] absl::StatusOr<VerdictSummary> SummariseVerdict(
    const Dataset& dataset, const std::vector<Split>& splits,
    const std::vector<EngineSummary>& engines,
    const std::vector<std::vector<EpisodeDetection>>& detections,
    const VerdictOptions& options);

}  // namespace wentwrong::eval
