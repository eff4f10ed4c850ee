// Training of the nominal detector: the schema fitted as train::TrainEngine
// fits it, one HMM per action type on the SAFE steps (labelled fit from a
// split of each run into equal parts, then Baum-Welch), and thresholds
// calibrated on the same steps. See docs/detection.md.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <iterator>
#include <limits>
#include <optional>
#include <set>
#include <utility>

#include "absl/strings/str_cat.h"
#include "engine/core/status_macros.h"
#include "engine/detect/detector.h"
#include "engine/detect/detector_model.h"
#include "engine/features/encoder.h"
#include "engine/model/bundle_file.h"
#include "engine/model/clock.h"
#include "engine/train/train.h"

namespace wentwrong::detect {

absl::Status ValidateDetectorTrainOptions(const DetectorTrainOptions& o) {
  auto bad = [](const std::string& what) {
    return absl::InvalidArgumentError(absl::StrCat("detector: ", what));
  };
  if (o.states < 1 || o.states > hmm::kMaxStates) {
    return bad(
        absl::StrCat("states is ", o.states, ", want 1 .. ", hmm::kMaxStates));
  }
  if (o.iterations < 0) {
    return bad(absl::StrCat("iterations is ", o.iterations, ", want >= 0"));
  }
  if (o.window < 1 || o.window > internal::kMaxWindow) {
    return bad(absl::StrCat("window is ", o.window, ", want 1 .. ",
                            internal::kMaxWindow));
  }
  if (!(o.false_alarm_rate > 0 && o.false_alarm_rate < 1)) {
    return bad(absl::StrCat("false_alarm_rate is ", o.false_alarm_rate,
                            ", want a fraction in (0, 1)"));
  }
  if (!(o.run_false_alarm_rate >= 0 && o.run_false_alarm_rate < 1)) {
    return bad(absl::StrCat("run_false_alarm_rate is ", o.run_false_alarm_rate,
                            ", want a fraction in [0, 1)"));
  }
  if (o.min_steps_per_action < 1) {
    return bad(absl::StrCat("min_steps_per_action is ", o.min_steps_per_action,
                            ", want >= 1"));
  }
  if (o.calibration_folds < 0) {
    return bad(absl::StrCat("calibration_folds is ", o.calibration_folds,
                            ", want >= 0"));
  }
  if (o.threshold_bins < 1 || o.threshold_bins > internal::kMaxBins) {
    return bad(absl::StrCat("threshold_bins is ", o.threshold_bins,
                            ", want 1 .. ", internal::kMaxBins));
  }
  if (o.tune && o.calibration_folds < 2) {
    return bad(absl::StrCat("tune needs calibration_folds >= 2, got ",
                            o.calibration_folds));
  }
  if (!(o.variance_floor > 0) || !std::isfinite(o.variance_floor)) {
    return bad(absl::StrCat("variance_floor is ", o.variance_floor,
                            ", want a positive number"));
  }
  return absl::OkStatus();
}

namespace {

using internal::DetectorModel;

absl::Status CheckIndices(const Dataset& dataset,
                          const std::vector<int>& episodes) {
  if (episodes.empty()) {
    return absl::InvalidArgumentError("detector: no training episodes");
  }
  std::set<int> seen;
  for (int i : episodes) {
    if (i < 0 || i >= static_cast<int>(dataset.episodes.size())) {
      return absl::InvalidArgumentError(
          absl::StrCat("detector: episode index ", i,
                       " outside the data "
                       "set's ",
                       dataset.episodes.size(), " episodes"));
    }
    if (!seen.insert(i).second) {
      return absl::InvalidArgumentError(
          absl::StrCat("detector: episode ", dataset.episodes[i].info.id(),
                       " listed twice"));
    }
  }
  return absl::OkStatus();
}

// A maximal run of consecutive SAFE steps of one episode; or, for tuning,
// a whole episode with an anomaly, `onset` its first step not SAFE.
struct SafeRun {
  int episode = 0;  // position in the training episode list
  FeatureMatrix x;
  std::vector<int> context;  // the detector's context per step
  int onset = -1;
};

int ActionOf(const v1::EpisodeStep& step) {
  const v1::Observation& o = step.observation();
  if (!o.has_manipulation()) return 0;
  return internal::ClampAction(o.manipulation().action().type());
}

// The safe runs of `episodes`; with `anomalous` not null, also every
// episode with an anomaly, whole.
absl::StatusOr<std::vector<SafeRun>> SafeRuns(const Dataset& dataset,
                                              const std::vector<int>& episodes,
                                              const FeatureEncoder& encoder,
                                              const DetectorModel& contexts,
                                              std::vector<SafeRun>* anomalous) {
  const std::string& safe = dataset.info.classes(0);
  std::vector<SafeRun> runs;
  for (size_t pos = 0; pos < episodes.size(); ++pos) {
    const Episode& e = dataset.episodes[episodes[pos]];
    absl::StatusOr<FeatureMatrix> x = EncodeEpisode(encoder, e);
    if (!x.ok()) {
      return absl::InvalidArgumentError(absl::StrCat(
          "detector: episode ", e.info.id(), ": ", x.status().message()));
    }
    const int t_count = static_cast<int>(e.steps.size());
    std::vector<int> context;
    for (int k = 0; k < t_count; ++k) {
      context.push_back(
          contexts.ContextOf(x->row(k).data(), ActionOf(e.steps[k])));
    }
    int onset = 0;
    while (onset < t_count && e.steps[onset].label() == safe) ++onset;
    if (anomalous != nullptr && onset < t_count) {
      anomalous->push_back(
          {static_cast<int>(pos), *x, context, static_cast<int>(onset)});
    }
    for (int t = 0; t < t_count;) {
      if (e.steps[t].label() != safe) {
        ++t;
        continue;
      }
      int end = t;
      while (end < t_count && e.steps[end].label() == safe) ++end;
      SafeRun run;
      run.episode = static_cast<int>(pos);
      run.x = x->middleRows(t, end - t);
      run.context.assign(context.begin() + t, context.begin() + end);
      runs.push_back(std::move(run));
      t = end;
    }
  }
  return runs;
}

// The sequences one context's model is fitted on: the stretches of the
// safe runs in `context` (every whole run for context 0).
std::vector<FeatureMatrix> Segments(const std::vector<SafeRun>& runs,
                                    int context) {
  std::vector<FeatureMatrix> out;
  for (const SafeRun& run : runs) {
    const int t_count = static_cast<int>(run.context.size());
    if (context == 0) {
      out.push_back(run.x);
      continue;
    }
    for (int t = 0; t < t_count;) {
      if (run.context[t] != context) {
        ++t;
        continue;
      }
      int end = t;
      while (end < t_count && run.context[end] == context) ++end;
      out.push_back(run.x.middleRows(t, end - t));
      t = end;
    }
  }
  return out;
}

// Labelled fit (each segment split into `states` equal parts in time, so
// that the states start as its beginning, middle and end), then Baum-Welch.
absl::StatusOr<hmm::HmmModel> FitAction(
    const std::vector<FeatureMatrix>& segments,
    const std::vector<hmm::EmissionKind>& kinds,
    const DetectorTrainOptions& options) {
  std::vector<const FeatureMatrix*> x;
  std::vector<Labels> labels;
  for (const FeatureMatrix& s : segments) {
    x.push_back(&s);
    const long n = s.rows();
    Labels& y = labels.emplace_back(n);
    for (long t = 0; t < n; ++t) {
      y[t] = static_cast<int>(t * options.states / n);
    }
  }
  std::vector<const Labels*> y;
  for (const Labels& l : labels) y.push_back(&l);
  const hmm::FitOptions fit{.variance_floor = options.variance_floor};
  WW_ASSIGN_OR_RETURN(
      hmm::HmmModel model,
      hmm::HmmModel::FitFromLabels(options.states, kinds, x, y, fit));
  for (int it = 0; it < options.iterations; ++it) {
    hmm::SufficientStats stats = model.EmptyStats();
    for (const FeatureMatrix& s : segments) model.Accumulate(s, &stats);
    WW_ASSIGN_OR_RETURN(model, model.Maximize(stats, fit));
  }
  return model;
}

// The value v such that at most `rate` of `scores` exceed it.
double Quantile(std::vector<double> scores, double rate) {
  std::sort(scores.begin(), scores.end());
  const double n = static_cast<double>(scores.size());
  long k = static_cast<long>(std::ceil((1 - rate) * n)) - 1;
  k = std::clamp<long>(k, 0, static_cast<long>(scores.size()) - 1);
  return scores[k];
}

// One run's raw scores, step by step, and the steps' threshold slots
// (DetectorModel::Slot).
struct RunScores {
  std::vector<double> raw;
  std::vector<int> slot;
};

// The raw scores of the safe runs, run as the detector runs.
std::vector<RunScores> RawScores(const DetectorModel& model,
                                 const std::vector<SafeRun>& runs) {
  std::vector<RunScores> scores;
  for (const SafeRun& run : runs) {
    internal::WindowScorer scorer(model);
    RunScores& r = scores.emplace_back();
    for (long t = 0; t < run.x.rows(); ++t) {
      r.raw.push_back(scorer.Step(run.x.row(t).data(), run.context[t]));
      r.slot.push_back(model.Slot(run.context[t], scorer.steps_in_context()));
    }
  }
  return scores;
}

// Safe steps per context.
std::vector<long> CountSteps(const std::vector<SafeRun>& runs, int contexts) {
  std::vector<long> steps(contexts, 0);
  for (const SafeRun& run : runs) {
    for (int c : run.context) ++steps[c];
  }
  return steps;
}

// Every context's model fitted on `runs`, as stored in a bundle (float
// tensors), so that scores computed with it are those Load's detector
// gives. `layout` gives the kinds, the context features and the number of
// contexts (its models); thresholds are left at 0.
absl::StatusOr<DetectorModel> FitModels(const std::vector<SafeRun>& runs,
                                        const DetectorModel& layout,
                                        int contexts,
                                        const DetectorTrainOptions& options) {
  const std::vector<long> steps = CountSteps(runs, contexts);
  DetectorModel fitted;
  fitted.kinds = layout.kinds;
  fitted.context_features = layout.context_features;
  fitted.window = options.window;
  fitted.bins = options.threshold_bins;
  fitted.threshold.assign(contexts * fitted.bins, 0.0);
  for (int a = 0; a < contexts; ++a) {
    fitted.shared.push_back(a > 0 && steps[a] < options.min_steps_per_action);
    if (fitted.shared[a]) {
      fitted.models.push_back(fitted.models[0]);
      continue;
    }
    absl::StatusOr<hmm::HmmModel> m =
        FitAction(Segments(runs, a), layout.kinds, options);
    if (!m.ok()) {
      return absl::Status(
          m.status().code(),
          absl::StrCat("detector: context ", a, ": ", m.status().message()));
    }
    fitted.models.push_back(*std::move(m));
  }
  v1::ModelBundle stored;
  internal::WriteDetectorModel(fitted, &stored);
  return internal::ReadDetectorModel(stored);
}

// The models the calibration scores come from: with two or more folds (of
// whole episodes), fold k's model is fitted on the safe runs of the other
// folds; with fewer, none (the final model scores its own runs).
absl::StatusOr<std::vector<DetectorModel>> FoldModels(
    const std::vector<SafeRun>& runs, int folds,
    const DetectorModel& final_model, const DetectorTrainOptions& options) {
  std::vector<DetectorModel> models;
  if (folds < 2) return models;
  for (int k = 0; k < folds; ++k) {
    std::vector<SafeRun> fit;
    for (const SafeRun& run : runs) {
      if (run.episode % folds != k) fit.push_back(run);
    }
    if (fit.empty()) {
      models.push_back(final_model);  // scores nothing: no run is held out
      continue;
    }
    WW_ASSIGN_OR_RETURN(
        DetectorModel m,
        FitModels(fit, final_model, final_model.num_contexts(), options));
    models.push_back(std::move(m));
  }
  return models;
}

// The scores of `runs` with `window` and threshold `bins`: each run scored by
// the model of its fold (by the final model without folds).
std::vector<RunScores> HeldOutScores(const std::vector<SafeRun>& runs,
                                     const std::vector<DetectorModel>& folds,
                                     const DetectorModel& final_model,
                                     int window, int bins) {
  std::vector<RunScores> scores;
  const int n = static_cast<int>(folds.size());
  for (int k = 0; k < std::max(n, 1); ++k) {
    std::vector<SafeRun> held;
    for (const SafeRun& run : runs) {
      if (n == 0 || run.episode % n == k) held.push_back(run);
    }
    if (held.empty()) continue;
    DetectorModel m = n == 0 ? final_model : folds[k];
    m.window = window;
    m.bins = bins;
    std::vector<RunScores> fold = RawScores(m, held);
    std::move(fold.begin(), fold.end(), std::back_inserter(scores));
  }
  return scores;
}

// The fraction of the scored steps above their context's threshold, and
// the fraction of the runs with any such step.
struct FiringRates {
  double steps = 0;
  double runs = 0;
};
FiringRates Firing(const std::vector<RunScores>& scores,
                   const DetectorModel& model) {
  long fired = 0, all = 0, runs_fired = 0;
  for (const RunScores& r : scores) {
    bool any = false;
    for (size_t t = 0; t < r.raw.size(); ++t) {
      const bool fires = r.raw[t] > model.threshold[r.slot[t]];
      fired += fires ? 1 : 0;
      any = any || fires;
    }
    all += static_cast<long>(r.raw.size());
    runs_fired += any ? 1 : 0;
  }
  FiringRates rates;
  if (all > 0) rates.steps = static_cast<double>(fired) / all;
  if (!scores.empty()) {
    rates.runs = static_cast<double>(runs_fired) / scores.size();
  }
  return rates;
}

// Sets model->threshold from `scores`: per slot (context and bin) the (1 -
// false_alarm_rate) quantile of its steps when it has min_steps_per_action
// of them, else that of its context's steps, else that of all of them;
// then, with run_false_alarm_rate > 0, if more than that fraction of the
// runs has a step above its threshold, every threshold rises by the one
// offset that brings the fraction down to it.
void Calibrate(const std::vector<RunScores>& scores,
               const DetectorTrainOptions& options, DetectorModel* model) {
  const int bins = model->bins;
  const int slots = model->num_contexts() * bins;
  std::vector<std::vector<double>> by_slot(slots);
  std::vector<double> all;
  for (const RunScores& r : scores) {
    for (size_t t = 0; t < r.raw.size(); ++t) {
      by_slot[r.slot[t]].push_back(r.raw[t]);
      all.push_back(r.raw[t]);
    }
  }
  const double rate = options.false_alarm_rate;
  const auto enough = [&](const std::vector<double>& v) {
    return static_cast<int>(v.size()) >= options.min_steps_per_action;
  };
  const double pooled = Quantile(all, rate);
  for (int a = 0; a < model->num_contexts(); ++a) {
    std::vector<double> context;
    for (int b = 0; b < bins; ++b) {
      const std::vector<double>& v = by_slot[a * bins + b];
      context.insert(context.end(), v.begin(), v.end());
    }
    const double own = enough(context) ? Quantile(context, rate) : pooled;
    for (int b = 0; b < bins; ++b) {
      const std::vector<double>& v = by_slot[a * bins + b];
      model->threshold[a * bins + b] = enough(v) ? Quantile(v, rate) : own;
    }
  }
  if (options.run_false_alarm_rate <= 0 || scores.empty()) return;
  // Each run's largest excess over its steps' thresholds.
  std::vector<double> excess;
  for (const RunScores& r : scores) {
    double worst = -std::numeric_limits<double>::infinity();
    for (size_t t = 0; t < r.raw.size(); ++t) {
      worst = std::max(worst, r.raw[t] - model->threshold[r.slot[t]]);
    }
    if (std::isfinite(worst)) excess.push_back(worst);
  }
  if (excess.empty()) return;
  const double offset =
      std::max(0.0, Quantile(excess, options.run_false_alarm_rate));
  for (double& threshold : model->threshold) threshold += offset;
}

// The fraction of the anomalous episodes (scored whole, `onsets` their
// first anomalous steps) with a step at or after the onset above its
// context's threshold.
double HeldOutDetection(const std::vector<RunScores>& scores,
                        const std::vector<SafeRun>& anomalous,
                        const DetectorModel& model) {
  if (scores.empty()) return 0;
  long detected = 0;
  for (size_t i = 0; i < scores.size(); ++i) {
    const RunScores& r = scores[i];
    for (size_t t = anomalous[i].onset; t < r.raw.size(); ++t) {
      if (r.raw[t] > model.threshold[r.slot[t]]) {
        ++detected;
        break;
      }
    }
  }
  return static_cast<double>(detected) / static_cast<double>(scores.size());
}

// What --tune chose and how the choices did on the held-out runs.
struct TuneResult {
  int window = 0;
  int bins = 1;
  double false_alarm_rate = 0;
  double detection = 0;                // of the held-out anomalous episodes
  double run_alarms = 0;               // of the held-out safe runs
  std::vector<RunScores> calibration;  // the chosen window's safe scores
};

// Chooses window, false_alarm_rate and threshold_bins from kTuneWindows x
// kTuneRates x kTuneBins, the
// thresholds of each choice calibrated on the held-out safe runs as Calibrate
// sets them (so the run false-alarm bound holds for every choice): the choice
// with the largest fraction of held-out anomalous training episodes
// detected at or after their onset minus the fraction of held-out safe runs
// that fire (a pair that buys detections with as many false alarms is no
// better); ties go to the first in grid order (the defaults first).
TuneResult Tune(const std::vector<SafeRun>& runs,
                const std::vector<SafeRun>& anomalous,
                const std::vector<DetectorModel>& folds,
                const DetectorModel& final_model,
                const DetectorTrainOptions& options) {
  std::vector<int> windows = {options.window};
  for (int w : kTuneWindows) {
    if (w != options.window) windows.push_back(w);
  }
  std::vector<double> rates = {options.false_alarm_rate};
  for (double r : kTuneRates) {
    if (r != options.false_alarm_rate) rates.push_back(r);
  }
  std::vector<std::pair<int, int>> shapes;  // window, bins
  std::vector<int> bins = {options.threshold_bins};
  for (int b : kTuneBins) {
    if (b != options.threshold_bins) bins.push_back(b);
  }
  for (int b : bins) {
    for (int w : windows) shapes.emplace_back(w, b);
  }
  TuneResult best;
  bool any = false;
  for (const auto& [w, nb] : shapes) {
    std::vector<RunScores> safe =
        HeldOutScores(runs, folds, final_model, w, nb);
    const std::vector<RunScores> bad =
        HeldOutScores(anomalous, folds, final_model, w, nb);
    // HeldOutScores groups the runs by fold; put the anomalous episodes in
    // the same order.
    std::vector<SafeRun> ordered;
    const int n = std::max<int>(static_cast<int>(folds.size()), 1);
    for (int k = 0; k < n; ++k) {
      for (const SafeRun& run : anomalous) {
        if (folds.empty() || run.episode % n == k) ordered.push_back(run);
      }
    }
    for (double r : rates) {
      DetectorTrainOptions o = options;
      o.false_alarm_rate = r;
      DetectorModel m = final_model;
      m.bins = nb;
      m.threshold.assign(m.num_contexts() * nb, 0.0);
      Calibrate(safe, o, &m);
      const double detection = HeldOutDetection(bad, ordered, m);
      const double alarms = Firing(safe, m).runs;
      if (!any || detection - alarms > best.detection - best.run_alarms) {
        best.window = w;
        best.bins = nb;
        best.false_alarm_rate = r;
        best.detection = detection;
        best.run_alarms = alarms;
        best.calibration = safe;
        any = true;
      }
    }
  }
  return best;
}

void RecordOptions(const DetectorTrainOptions& o,
                   const std::vector<long>& steps, v1::ModelBundle* bundle) {
  auto& h = *bundle->mutable_hyperparameters();
  h["states"] = o.states;
  h["iterations"] = o.iterations;
  h["false_alarm_rate"] = o.false_alarm_rate;
  h["run_false_alarm_rate"] = o.run_false_alarm_rate;
  h["min_steps_per_action"] = o.min_steps_per_action;
  h["variance_floor"] = o.variance_floor;
  h["calibration_folds"] = o.calibration_folds;
  h["threshold_bins"] = o.threshold_bins;
  for (size_t a = 0; a < steps.size(); ++a) {
    h[absl::StrCat("safe_steps.", a)] = static_cast<double>(steps[a]);
  }
}

// The layout of the detector for `schema` (kinds and context features) and
// its number of contexts.
absl::StatusOr<std::pair<DetectorModel, int>> Layout(
    const Dataset& dataset, const v1::FeatureSchema& schema,
    const DetectorTrainOptions& options) {
  DetectorModel layout;
  layout.kinds = internal::KindsFromSchema(schema);
  if (dataset.info.observation_kind() != kGenericKind ||
      options.context_column == kNoContextColumn) {
    return std::make_pair(std::move(layout), kNumActionTypes);
  }
  std::string column = options.context_column;
  if (column.empty()) {
    if (dataset.info.categorical_size() == 0) {
      return std::make_pair(std::move(layout), kNumActionTypes);
    }
    column = dataset.info.categorical(0).name();
  }
  layout.context_features = internal::ContextFeatures(schema, column);
  if (layout.context_features.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat("detector: context_column \"", column,
                     "\" is not a categorical column of the data set"));
  }
  const int contexts = static_cast<int>(layout.context_features.size()) + 1;
  return std::make_pair(std::move(layout), contexts);
}

}  // namespace

absl::StatusOr<v1::ModelBundle> TrainDetector(
    const Dataset& dataset, const std::vector<int>& train_episodes,
    const DetectorTrainOptions& options) {
  const auto start = std::chrono::steady_clock::now();
  WW_RETURN_IF_ERROR(ValidateDetectorTrainOptions(options));
  WW_RETURN_IF_ERROR(CheckIndices(dataset, train_episodes));
  if (dataset.info.classes_size() < 2) {
    return absl::InvalidArgumentError(
        "detector: the data set needs a safe class and an anomaly class");
  }
  std::vector<const Episode*> train;
  for (int i : train_episodes) train.push_back(&dataset.episodes[i]);
  WW_ASSIGN_OR_RETURN(v1::FeatureSchema schema, FitSchema(dataset.info, train));
  WW_ASSIGN_OR_RETURN(std::unique_ptr<FeatureEncoder> encoder,
                      FeatureEncoder::Create(schema));
  WW_ASSIGN_OR_RETURN(auto layout, Layout(dataset, schema, options));
  const int contexts = layout.second;
  std::vector<SafeRun> anomalous;
  WW_ASSIGN_OR_RETURN(const std::vector<SafeRun> runs,
                      SafeRuns(dataset, train_episodes, *encoder, layout.first,
                               options.tune ? &anomalous : nullptr));
  if (runs.empty()) {
    return absl::InvalidArgumentError(
        "detector: the training episodes have no SAFE step");
  }
  WW_ASSIGN_OR_RETURN(DetectorModel model,
                      FitModels(runs, layout.first, contexts, options));
  const int folds = std::min(options.calibration_folds,
                             static_cast<int>(train_episodes.size()));
  WW_ASSIGN_OR_RETURN(const std::vector<DetectorModel> fold_models,
                      FoldModels(runs, folds, model, options));
  DetectorTrainOptions chosen = options;
  std::vector<RunScores> calibration;
  std::optional<TuneResult> tuned;
  if (options.tune && !anomalous.empty()) {
    tuned = Tune(runs, anomalous, fold_models, model, options);
    chosen.window = tuned->window;
    chosen.false_alarm_rate = tuned->false_alarm_rate;
    chosen.threshold_bins = tuned->bins;
    calibration = std::move(tuned->calibration);
    model.window = chosen.window;
    model.bins = chosen.threshold_bins;
    model.threshold.assign(model.num_contexts() * model.bins, 0.0);
  } else {
    calibration = HeldOutScores(runs, fold_models, model, options.window,
                                options.threshold_bins);
  }
  Calibrate(calibration, chosen, &model);
  const FiringRates calibration_rate = Firing(calibration, model);
  const FiringRates train_rate = Firing(RawScores(model, runs), model);

  v1::ModelBundle bundle;
  bundle.set_format(model::kBundleFormat);
  bundle.set_engine(kDetectorBundleName);
  for (const std::string& c : dataset.info.classes()) bundle.add_classes(c);
  *bundle.mutable_schema() = schema;
  internal::WriteDetectorModel(model, &bundle);
  RecordOptions(chosen, CountSteps(runs, contexts), &bundle);
  (*bundle.mutable_hyperparameters())["tuned"] = tuned.has_value() ? 1 : 0;
  v1::Provenance* p = bundle.mutable_provenance();
  p->set_data_name(dataset.info.name());
  p->set_data_hash(train::HashEpisodes(dataset, train_episodes));
  p->set_train_episodes(static_cast<uint32_t>(train_episodes.size()));
  p->set_seed(options.seed);
  p->set_epochs(static_cast<uint32_t>(options.iterations));
  p->set_train_seconds(
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
          .count());
  p->set_created_at(model::FormatRfc3339(std::chrono::system_clock::now()));
  p->set_tool_version(train::ToolVersion());
  auto& metrics = *p->mutable_metrics();
  metrics["train_false_alarm_rate"] = train_rate.steps;
  metrics["calibration_false_alarm_rate"] = calibration_rate.steps;
  metrics["train_run_false_alarm_rate"] = train_rate.runs;
  metrics["calibration_run_false_alarm_rate"] = calibration_rate.runs;
  if (tuned.has_value()) {
    metrics["tune_heldout_detection"] = tuned->detection;
    metrics["tune_heldout_run_false_alarm_rate"] = tuned->run_alarms;
  }
  if (absl::Status valid = model::ValidateBundle(bundle); !valid.ok()) {
    return absl::InternalError(
        absl::StrCat("detector: made an invalid bundle: ", valid.message()));
  }
  return bundle;
}

}  // namespace wentwrong::detect
