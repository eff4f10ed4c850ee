// Per-split outcomes of an engine and their summary over the splits: the
// numbers of the paper's table and confusion matrices.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "engine/core/types.h"
#include "engine/eval/detection_summary.h"
#include "engine/eval/metrics.h"
#include "engine/eval/verdict_summary.h"
#include "wentwrong/v1/model.pb.h"

namespace wentwrong::eval {

// What one engine did on the test episodes of one split.
struct SplitOutcome {
  ConfusionMatrix steps;      // every test step: gold label vs predicted
  ConfusionMatrix cases;      // anomalous test episodes: cause vs voted cause
  ConfusionMatrix cases_all;  // every test episode, safe ones included
  double train_seconds = 0;
  // Per test episode, the engine's step labels (for the consensus).
  std::vector<Labels> test_labels;
  // Per test episode (the split's test order), the engine's verdicts at End
  // and at the first detection, for the end-to-end verdict.
  std::vector<EpisodeVerdicts> verdicts;
  // The trained bundle, when EvalOptions::keep_bundles.
  std::optional<v1::ModelBundle> bundle;
};

struct MetricSummary {
  MeanStd precision;
  MeanStd recall;
  MeanStd f1;
};

struct EngineSummary {
  std::string engine;
  // Per class (index as in the class list), over the splits where the class
  // is present (ClassScores::present).
  std::vector<MetricSummary> classes;
  // The paper's Overall column: the mean over the classes of their means,
  // and the mean over the classes of their standard deviations.
  MetricSummary overall;
  // Another view of the same: each split's macro average over its present
  // classes, then mean and standard deviation of those over the splits.
  MetricSummary overall_per_split;
  // Summed over the splits.
  ConfusionMatrix steps;
  ConfusionMatrix cases;
  ConfusionMatrix cases_all;
  // Fraction of episodes whose voted cause is right, over the splits that
  // have such episodes.
  MeanStd case_accuracy;
  MeanStd case_all_accuracy;
  MeanStd train_seconds;
  std::vector<SplitOutcome> splits;
};

// Summarises `splits` (at least one, each with num_classes-class matrices).
// InvalidArgument if there are none or their sizes differ.
[[nodiscard]] absl::StatusOr<EngineSummary> SummariseEngine(
    const std::string& engine, int num_classes,
    std::vector<SplitOutcome> splits);

// What --tune chose for one engine (engine/eval/tune.h).
struct TuningSummary {
  std::vector<std::string> grid;  // FormatParams of every grid point
  std::vector<int> chosen;        // per split, the chosen point
  // Per split, every point's inner episode accuracy (-1: not run, over the
  // time budget).
  std::vector<std::vector<double>> inner_accuracy;
};

// A whole evaluation: what was run and what every engine did.
struct EvalReport {
  std::string data;  // the data set's name
  int splits = 0;
  double train_fraction = 0;
  uint64_t seed = 0;
  bool stratified = true;
  std::vector<std::string> classes;  // 0 is safe
  int episodes = 0;                  // in the data set
  int test_episodes = 0;             // per split
  // Per split, the ids of its test episodes (data set order).
  std::vector<std::vector<std::string>> test_ids;
  std::vector<EngineSummary> engines;
  // The off-the-shelf episode classifiers (engine/eval/baseline.h) on the
  // same splits, when run: summarised as engines whose step matrices are
  // empty (they label episodes, not steps).
  std::vector<EngineSummary> baselines;
  // Per engine (report.engines order), its consensus weight on every split
  // (engine/identify/consensus.h), when the consensus was scored.
  std::vector<std::vector<double>> consensus_weights;
  // How the consensus was made: "weighted" or "majority"; empty without one.
  std::string consensus_rule;
  int inner_folds = 0;
  // Per engine (report.engines order), with --tune.
  std::vector<TuningSummary> tuning;
  // Detection figures, when the evaluation scored detection.
  std::optional<DetectionSummary> detection;
  // The end-to-end verdict: what the service answers (always made).
  std::optional<VerdictSummary> verdict;
  // With EvalOptions::keep_bundles and detection, each split's detector.
  std::vector<v1::ModelBundle> detector_bundles;
  double wall_seconds = 0;
};

}  // namespace wentwrong::eval
