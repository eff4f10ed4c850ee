// Training of the nominal detector: the schema fitted as train::TrainEngine
// fits it, one HMM per action type on the SAFE steps (labelled fit from a
// split of each run into equal parts, then Baum-Welch), and thresholds
// calibrated on the same steps. See docs/detection.md.
#include <algorithm>
#include <chrono>
#include <cmath>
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
  if (o.min_steps_per_action < 1) {
    return bad(absl::StrCat("min_steps_per_action is ", o.min_steps_per_action,
                            ", want >= 1"));
  }
  if (o.calibration_folds < 0) {
    return bad(absl::StrCat("calibration_folds is ", o.calibration_folds,
                            ", want >= 0"));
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

// A maximal run of consecutive SAFE steps of one episode.
struct SafeRun {
  int episode = 0;  // position in the training episode list
  FeatureMatrix x;
  std::vector<int> action;  // clamped ActionType per step
};

int ActionOf(const v1::EpisodeStep& step) {
  const v1::Observation& o = step.observation();
  if (!o.has_manipulation()) return 0;
  return internal::ClampAction(o.manipulation().action().type());
}

absl::StatusOr<std::vector<SafeRun>> SafeRuns(const Dataset& dataset,
                                              const std::vector<int>& episodes,
                                              const FeatureEncoder& encoder) {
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
      for (int k = t; k < end; ++k) run.action.push_back(ActionOf(e.steps[k]));
      runs.push_back(std::move(run));
      t = end;
    }
  }
  return runs;
}

// The sequences one action's model is fitted on: the stretches of the safe
// runs where `action` runs (every whole run for action 0).
std::vector<FeatureMatrix> Segments(const std::vector<SafeRun>& runs,
                                    int action) {
  std::vector<FeatureMatrix> out;
  for (const SafeRun& run : runs) {
    const int t_count = static_cast<int>(run.action.size());
    if (action == 0) {
      out.push_back(run.x);
      continue;
    }
    for (int t = 0; t < t_count;) {
      if (run.action[t] != action) {
        ++t;
        continue;
      }
      int end = t;
      while (end < t_count && run.action[end] == action) ++end;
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

// Per action, the raw scores of the safe steps, run as the detector runs.
std::vector<std::vector<double>> RawScores(const DetectorModel& model,
                                           const std::vector<SafeRun>& runs) {
  std::vector<std::vector<double>> scores(kNumActionTypes);
  for (const SafeRun& run : runs) {
    internal::WindowScorer scorer(model);
    for (long t = 0; t < run.x.rows(); ++t) {
      scores[run.action[t]].push_back(
          scorer.Step(run.x.row(t).data(), run.action[t]));
    }
  }
  return scores;
}

// Safe steps per action type.
std::vector<long> CountSteps(const std::vector<SafeRun>& runs) {
  std::vector<long> steps(kNumActionTypes, 0);
  for (const SafeRun& run : runs) {
    for (int a : run.action) ++steps[a];
  }
  return steps;
}

// Every action's model fitted on `runs`, as stored in a bundle (float
// tensors), so that scores computed with it are those Load's detector
// gives. Thresholds are left at 0.
absl::StatusOr<DetectorModel> FitModels(
    const std::vector<SafeRun>& runs,
    const std::vector<hmm::EmissionKind>& kinds,
    const DetectorTrainOptions& options) {
  const std::vector<long> steps = CountSteps(runs);
  DetectorModel fitted;
  fitted.kinds = kinds;
  fitted.window = options.window;
  for (int a = 0; a < kNumActionTypes; ++a) {
    fitted.shared[a] = a > 0 && steps[a] < options.min_steps_per_action;
    if (fitted.shared[a]) {
      fitted.models.push_back(fitted.models[0]);
      continue;
    }
    absl::StatusOr<hmm::HmmModel> m =
        FitAction(Segments(runs, a), kinds, options);
    if (!m.ok()) {
      return absl::Status(
          m.status().code(),
          absl::StrCat("detector: action ", a, ": ", m.status().message()));
    }
    fitted.models.push_back(*std::move(m));
  }
  v1::ModelBundle stored;
  internal::WriteDetectorModel(fitted, &stored);
  return internal::ReadDetectorModel(stored);
}

// The raw scores the thresholds are calibrated on: with two or more folds
// (of whole episodes), each fold's safe steps scored by models fitted on
// the other folds; otherwise the final model's scores of its own steps.
absl::StatusOr<std::vector<std::vector<double>>> CalibrationScores(
    const std::vector<SafeRun>& runs, int episodes,
    const DetectorModel& final_model, const DetectorTrainOptions& options) {
  const int folds = std::min(options.calibration_folds, episodes);
  if (folds < 2) return RawScores(final_model, runs);
  std::vector<std::vector<double>> scores(kNumActionTypes);
  for (int k = 0; k < folds; ++k) {
    std::vector<SafeRun> fit, held;
    for (const SafeRun& run : runs) {
      (run.episode % folds == k ? held : fit).push_back(run);
    }
    if (fit.empty() || held.empty()) continue;
    WW_ASSIGN_OR_RETURN(const DetectorModel m,
                        FitModels(fit, final_model.kinds, options));
    const std::vector<std::vector<double>> fold = RawScores(m, held);
    for (int a = 0; a < kNumActionTypes; ++a) {
      scores[a].insert(scores[a].end(), fold[a].begin(), fold[a].end());
    }
  }
  return scores;
}

// The fraction of `scores` above their action's threshold.
double FiringRate(const std::vector<std::vector<double>>& scores,
                  const DetectorModel& model) {
  long fired = 0, all = 0;
  for (int a = 0; a < kNumActionTypes; ++a) {
    for (double s : scores[a]) fired += s > model.threshold[a] ? 1 : 0;
    all += static_cast<long>(scores[a].size());
  }
  return all > 0 ? static_cast<double>(fired) / static_cast<double>(all) : 0;
}

// Sets model->threshold from `scores`: per action its own quantile when it
// has min_steps_per_action scores, else the quantile of all of them.
void Calibrate(const std::vector<std::vector<double>>& scores,
               const DetectorTrainOptions& options, DetectorModel* model) {
  std::vector<double> all;
  for (const auto& s : scores) all.insert(all.end(), s.begin(), s.end());
  const double pooled = Quantile(all, options.false_alarm_rate);
  for (int a = 0; a < kNumActionTypes; ++a) {
    const bool own =
        static_cast<int>(scores[a].size()) >= options.min_steps_per_action;
    model->threshold[a] =
        own ? Quantile(scores[a], options.false_alarm_rate) : pooled;
  }
}

void RecordOptions(const DetectorTrainOptions& o,
                   const std::vector<long>& steps, v1::ModelBundle* bundle) {
  auto& h = *bundle->mutable_hyperparameters();
  h["states"] = o.states;
  h["iterations"] = o.iterations;
  h["false_alarm_rate"] = o.false_alarm_rate;
  h["min_steps_per_action"] = o.min_steps_per_action;
  h["variance_floor"] = o.variance_floor;
  h["calibration_folds"] = o.calibration_folds;
  for (int a = 0; a < kNumActionTypes; ++a) {
    h[absl::StrCat("safe_steps.", a)] = static_cast<double>(steps[a]);
  }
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
  WW_ASSIGN_OR_RETURN(const std::vector<SafeRun> runs,
                      SafeRuns(dataset, train_episodes, *encoder));
  if (runs.empty()) {
    return absl::InvalidArgumentError(
        "detector: the training episodes have no SAFE step");
  }
  WW_ASSIGN_OR_RETURN(
      DetectorModel model,
      FitModels(runs, internal::KindsFromSchema(schema), options));
  WW_ASSIGN_OR_RETURN(
      const auto calibration,
      CalibrationScores(runs, static_cast<int>(train_episodes.size()), model,
                        options));
  Calibrate(calibration, options, &model);
  const double calibration_rate = FiringRate(calibration, model);
  const double train_rate = FiringRate(RawScores(model, runs), model);

  v1::ModelBundle bundle;
  bundle.set_format(model::kBundleFormat);
  bundle.set_engine(kDetectorBundleName);
  for (const std::string& c : dataset.info.classes()) bundle.add_classes(c);
  *bundle.mutable_schema() = schema;
  internal::WriteDetectorModel(model, &bundle);
  RecordOptions(options, CountSteps(runs), &bundle);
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
  (*p->mutable_metrics())["train_false_alarm_rate"] = train_rate;
  (*p->mutable_metrics())["calibration_false_alarm_rate"] = calibration_rate;
  if (absl::Status valid = model::ValidateBundle(bundle); !valid.ok()) {
    return absl::InternalError(
        absl::StrCat("detector: made an invalid bundle: ", valid.message()));
  }
  return bundle;
}

}  // namespace wentwrong::detect
