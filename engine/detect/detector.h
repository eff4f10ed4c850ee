// Anomaly detection, in the spirit of Altan & Sariel's detector of nominal
// execution: for every context (the action type of manipulation data, the
// value of a categorical context column of generic data), an HMM of SAFE
// behaviour; a step is anomalous when the windowed log-likelihood of the
// recent steps under the running context's model falls below a threshold
// calibrated on the training data for a target false-alarm rate. See
// docs/detection.md.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "engine/core/types.h"
#include "engine/data/dataset.h"
#include "wentwrong/v1/model.pb.h"

namespace wentwrong::detect {

// The ModelBundle.engine value of a detector bundle; it is stored beside the
// engines of a model set as detector.pb, with the same schema and classes.
inline constexpr char kDetectorBundleName[] =
    "detector";  // = model::kDetectorBundleEngine

// Action types run from 0 (none) to kNumActionTypes - 1 (ActionType values).
inline constexpr int kNumActionTypes = 7;

// DetectorTrainOptions::context_column for one model of every step of a
// generic data set.
inline constexpr char kNoContextColumn[] = "none";

// The grid DetectorTrainOptions::tune searches.
inline constexpr int kTuneWindows[] = {5, 10, 20, 40};
inline constexpr double kTuneRates[] = {0.001, 0.003, 0.01};
inline constexpr int kTuneBins[] = {1, 4};

struct DetectorTrainOptions {
  uint64_t seed = 1;
  // Hidden states of each context's nominal HMM (1 .. 4).
  int states = 3;
  // Baum-Welch iterations after the initial fit.
  int iterations = 5;
  // Steps in the windowed log-likelihood (1 .. 10000). Ten steps (1 s at
  // 10 Hz) smooth out single noisy readings (docs/detection.md).
  int window = 10;
  // Target fraction of safe training steps whose window would fire; the
  // threshold is the (1 - rate) quantile of the windowed scores on the safe
  // training steps, per context. In (0, 1). An episode has hundreds of
  // steps, so the per-step rate must be small for a safe episode to pass
  // without any alarm.
  double false_alarm_rate = 0.001;
  // The most safe runs (maximal stretches of SAFE steps of the calibration
  // episodes: whole safe episodes, the safe part before an anomaly) that may
  // have a step that fires: when the per-step thresholds let more of the
  // calibration runs fire, every context's threshold rises by one offset
  // until at most this fraction does. On runs of thousands of steps a
  // per-step rate alone decides little. 0: off. In [0, 1).
  double run_false_alarm_rate = 0.1;
  // The thresholds follow each context through its first steps: the steps
  // of a context's stretch fall into bins of `window` steps from its
  // beginning (the last bin holds every later step), each bin with its own
  // quantile, so the transient after a change of context (the window still
  // holding the previous context's steps, the filter restarting) does not
  // set the threshold of the settled steps, in the spirit of Wu et al.'s
  // threshold that follows the expected likelihood through a skill. 1: one
  // threshold per context. 1 .. 100.
  // The default 1 kept the simulated sets' false alarms (4 bins: 0.10 of
  // safe episodes against 0.03; docs/detection.md); tune may choose 4.
  int threshold_bins = 1;
  // Generic data sets: the categorical column whose value is a step's
  // context, as the action type is for manipulation data (one model and
  // one threshold per value). Empty: the first categorical column, if the
  // data set has one; kNoContextColumn: one model of every step.
  std::string context_column;
  // Choose window, false_alarm_rate and threshold_bins on the training
  // episodes (kTuneWindows x kTuneRates x kTuneBins, the values above
  // first): the choice with the
  // largest fraction of held-out anomalous training episodes detected at or
  // after their onset minus the fraction of held-out safe runs that fire,
  // every choice calibrated on the held-out safe runs of the calibration
  // folds (so run_false_alarm_rate bounds each). Needs
  // calibration_folds >= 2 and a training episode with an anomaly; without
  // one the values above are kept. wentwrong train/eval --detector-tune
  // (not implied by --tune: on the simulated sets it detects more but
  // raises the false alarms; docs/detection.md).
  bool tune = false;
  // A context with fewer safe training steps than this shares the model of
  // context 0 (any action or context), and the threshold calibrated on all
  // the safe steps.
  int min_steps_per_action = 50;
  // Smallest Gaussian variance of an emission (features are scaled to unit
  // variance over the training steps; a feature nearly constant while one
  // action runs must not make every small change an anomaly). > 0. The
  // default 0.3 halved the false alarms of 0.1 on the simulated sets
  // (docs/detection.md).
  double variance_floor = 0.3;
  // The thresholds are calibrated on scores of safe steps the scoring
  // models did not see: the training episodes are dealt into this many
  // folds and each fold is scored by models fitted on the others (the
  // detector itself is fitted on all of them). 0 or 1: on the final
  // model's scores of its own training steps, which are optimistic and
  // give more false alarms on new episodes. >= 0.
  int calibration_folds = 5;
};

// InvalidArgument naming the first option out of its documented range.
[[nodiscard]] absl::Status ValidateDetectorTrainOptions(
    const DetectorTrainOptions& options);

// Trains the detector on the SAFE-labelled steps of dataset.episodes[i] for
// every i in `train_episodes`, with the feature schema fitted on those
// episodes (the same schema train::TrainEngine fits, so the bundle can join
// their model set). InvalidArgument for bad indices or options, or when
// there are no safe steps.
[[nodiscard]] absl::StatusOr<v1::ModelBundle> TrainDetector(
    const Dataset& dataset, const std::vector<int>& train_episodes,
    const DetectorTrainOptions& options);

// The per-episode state: the running context's filter and the recent
// window. When the context changes, the filter restarts from the new
// context's initial state distribution; the window keeps running across the
// change. Not thread-safe; one per episode.
class DetectorState {
 public:
  virtual ~DetectorState() = default;
  // Consumes x_t (num_features() floats) while `action` (an ActionType
  // value; out-of-range values count as 0) runs, and returns the step's
  // score: the negative windowed log-likelihood per step minus the
  // threshold of the step's context (the action; for a generic detector,
  // the context column's value read from x) and bin. A score > 0 fires.
  // O(1) per step.
  virtual double Step(const float* x, int action) = 0;
};

// A trained detector. Immutable, safe for concurrent use.
class NominalDetector {
 public:
  virtual ~NominalDetector() = default;
  NominalDetector(const NominalDetector&) = delete;
  NominalDetector& operator=(const NominalDetector&) = delete;

  // Builds the detector from a bundle with engine kDetectorBundleName.
  // InvalidArgument naming the parameter for a missing or inconsistent
  // tensor.
  [[nodiscard]] static absl::StatusOr<std::unique_ptr<NominalDetector>> Load(
      const v1::ModelBundle& bundle);

  virtual int num_features() const = 0;
  virtual int window() const = 0;
  // A fresh episode state. It refers to this detector, which must outlive
  // it.
  virtual std::unique_ptr<DetectorState> NewState() const = 0;

 protected:
  NominalDetector() = default;
};

}  // namespace wentwrong::detect
