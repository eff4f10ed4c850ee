// Detection in the evaluation protocol: on each split, the nominal detector
// is trained on the training episodes and, with the expectation rules, run
// over every test episode as a session would run it, step by step.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "engine/data/dataset.h"
#include "engine/detect/detector.h"
#include "engine/detect/expectations.h"
#include "engine/eval/detection_summary.h"

namespace wentwrong::eval {

struct DetectionOptions {
  // Score detection at all (default true).
  bool enabled = true;
  // How the detector is trained on each split (default: its defaults; the
  // seed is set per split as for the engines).
  detect::DetectorTrainOptions detector;
  // The rules (default: their defaults).
  detect::ExpectationOptions rules;
  // A detection more than this many seconds before the labelled onset is a
  // false alarm of the anomalous episode (default 1 s).
  double early_tolerance_s = 1.0;
};

// The labelled onset of an anomalous episode: the manifest's onset_t, else
// the time of its first step not labelled `safe` (of its first step when
// there is none); nothing for a safe episode.
std::optional<double> LabelledOnsetTime(const Episode& episode,
                                        const std::string& safe);

// What the trained detector (from `bundle`) and the rules do on the `test`
// episodes. InvalidArgument naming the episode for one that does not
// encode.
[[nodiscard]] absl::StatusOr<std::vector<EpisodeDetection>> DetectOnTest(
    const v1::ModelBundle& bundle, const Dataset& dataset,
    const std::vector<int>& test, const DetectionOptions& options);

// Trains the detector on `train` (with `seed`) and runs DetectOnTest;
// `train_seconds` receives the training time and `bundle` (if not null) the
// trained detector.
[[nodiscard]] absl::StatusOr<std::vector<EpisodeDetection>> DetectOnSplit(
    const Dataset& dataset, const std::vector<int>& train,
    const std::vector<int>& test, uint64_t seed,
    const DetectionOptions& options, double* train_seconds,
    v1::ModelBundle* bundle = nullptr);

// The figures of every method over the splits' detections.
DetectionSummary SummariseDetection(
    const std::vector<std::vector<EpisodeDetection>>& splits,
    const DetectionOptions& options, double train_seconds);

}  // namespace wentwrong::eval
