#include "engine/eval/protocol.h"

#include <atomic>
#include <chrono>
#include <map>
#include <mutex>
#include <optional>
#include <thread>
#include <tuple>

#include "absl/strings/str_cat.h"
#include "engine/core/status_macros.h"
#include "engine/eval/tune.h"
#include "engine/train/train.h"

namespace wentwrong::eval {
namespace {

using Clock = std::chrono::steady_clock;

// The gold cause of dataset.episodes[i], from its own step labels.
int EpisodeGold(const Dataset& dataset, int i) {
  const Episode& episode = dataset.episodes[i];
  Labels gold;
  for (const v1::EpisodeStep& step : episode.steps) {
    gold.push_back(std::max(0, ClassIndex(dataset.info, step.label())));
  }
  return GoldCause(dataset, episode, gold, dataset.info.classes_size());
}

// The baselines on every split, summarised as engines without steps.
absl::StatusOr<std::vector<EngineSummary>> RunAllBaselines(
    const Dataset& dataset, const std::vector<Split>& splits,
    const BaselineOptions& options) {
  const int n = dataset.info.classes_size();
  std::vector<std::vector<SplitOutcome>> outcomes(std::size(kBaselineNames));
  for (size_t s = 0; s < splits.size(); ++s) {
    std::vector<int> train_gold, gold;
    for (int i : splits[s].train) train_gold.push_back(EpisodeGold(dataset, i));
    for (int i : splits[s].test) gold.push_back(EpisodeGold(dataset, i));
    absl::StatusOr<std::vector<BaselineOutcome>> r = RunBaselines(
        dataset, splits[s].train, train_gold, splits[s].test, gold, options);
    if (!r.ok()) {
      return absl::Status(
          r.status().code(),
          absl::StrCat("split ", s + 1, ", baselines: ", r.status().message()));
    }
    for (size_t b = 0; b < r->size(); ++b) {
      SplitOutcome& o = outcomes[b].emplace_back();
      o.steps = ConfusionMatrix(n);
      o.cases = std::move((*r)[b].cases);
      o.cases_all = std::move((*r)[b].cases_all);
    }
  }
  std::vector<EngineSummary> out;
  for (size_t b = 0; b < outcomes.size(); ++b) {
    WW_ASSIGN_OR_RETURN(
        EngineSummary summary,
        SummariseEngine(kBaselineNames[b], n, std::move(outcomes[b])));
    out.push_back(std::move(summary));
  }
  return out;
}

struct Job {
  int split;
  int engine;
  int fold = -1;  // an inner validation fold of the split; -1: the split
  int grid = 0;   // the engine's grid point (its parameters)
};

// The first detection step of every test episode of each split (empty
// without detection).
using DetectionSteps = std::vector<std::vector<std::optional<int>>>;

// The inner validation folds of every split: subsets of its training
// episodes (data set indices), stratified as the splits are.
absl::StatusOr<std::vector<std::vector<Split>>> InnerFolds(
    const Dataset& dataset, const std::vector<Split>& splits,
    const EvalOptions& options) {
  std::vector<std::vector<Split>> out(splits.size());
  if (options.inner_folds < 1) return out;
  for (size_t s = 0; s < splits.size(); ++s) {
    absl::StatusOr<std::vector<Split>> folds =
        InnerSplits(dataset, splits[s].train, options.inner_folds,
                    options.split.seed * 1000003 + s, options.split.stratify);
    if (!folds.ok()) {
      return absl::Status(folds.status().code(),
                          absl::StrCat("split ", s + 1, ", inner folds: ",
                                       folds.status().message()));
    }
    out[s] = std::move(*folds);
  }
  return out;
}

absl::StatusOr<SplitOutcome> RunJob(const Dataset& dataset, const Split& split,
                                    int split_index, const std::string& engine,
                                    const ParamMap& params,
                                    const EvalOptions& options,
                                    const DetectionSteps& steps) {
  TrainOptions train_options;
  train_options.seed = options.split.seed + static_cast<uint64_t>(split_index);
  train_options.threads = 1;
  train_options.params = params;
  WW_ASSIGN_OR_RETURN(
      TrainResult trained,
      train::TrainEngine(dataset, split.train, engine, train_options));
  WW_ASSIGN_OR_RETURN(std::unique_ptr<Engine> model,
                      LoadEngine(trained.bundle));
  WW_ASSIGN_OR_RETURN(
      std::vector<LabelledSequence> test,
      train::EncodeEpisodes(trained.bundle, dataset, split.test));
  WW_ASSIGN_OR_RETURN(
      SplitOutcome outcome,
      ScoreOnTest(*model, dataset, split.test, test, options.verdict.vote,
                  steps.empty() ? nullptr : &steps[split_index]));
  outcome.train_seconds = trained.bundle.provenance().train_seconds();
  if (options.keep_bundles) outcome.bundle = std::move(trained.bundle);
  return outcome;
}

absl::Status CheckOptions(const EvalOptions& options) {
  if (options.engines.empty()) {
    return absl::InvalidArgumentError("no engine to evaluate");
  }
  if (const std::string bad = CheckVerdictOptions(options.verdict);
      !bad.empty()) {
    return absl::InvalidArgumentError(bad);
  }
  if (options.threads < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("threads is ", options.threads, ", at least 1 needed"));
  }
  for (size_t i = 0; i < options.engines.size(); ++i) {
    WW_RETURN_IF_ERROR(FindEngineKind(options.engines[i]).status());
    for (size_t j = 0; j < i; ++j) {
      if (options.engines[j] == options.engines[i]) {
        return absl::InvalidArgumentError(
            absl::StrCat("engine ", options.engines[i], " is named twice"));
      }
    }
  }
  return absl::OkStatus();
}

// Estimates the time left from the mean wall time of each engine's
// finished jobs (or of all finished jobs, for an engine with none yet).
class ProgressTracker {
 public:
  ProgressTracker(const std::vector<Job>& jobs, int engines, int workers)
      : seconds_(engines, 0.0),
        done_(engines, 0),
        left_(engines, 0),
        workers_(workers),
        total_(static_cast<int>(jobs.size())) {
    for (const Job& j : jobs) ++left_[j.engine];
  }

  // Records a finished job of `engine` that took `seconds`; returns the
  // progress report.
  EvalProgress Finish(const Job& job, const std::string& engine, double seconds,
                      double train_seconds, double elapsed) {
    seconds_[job.engine] += seconds;
    ++done_[job.engine];
    --left_[job.engine];
    ++finished_;
    double all = 0;
    for (double s : seconds_) all += s;
    const double mean_all = all / finished_;
    double remaining = 0;
    for (size_t e = 0; e < seconds_.size(); ++e) {
      const double mean = done_[e] > 0 ? seconds_[e] / done_[e] : mean_all;
      remaining += mean * left_[e];
    }
    return {finished_,     total_,  job.split,           engine,
            train_seconds, elapsed, remaining / workers_};
  }

 private:
  std::vector<double> seconds_;
  std::vector<int> done_;
  std::vector<int> left_;
  int workers_;
  int total_;
  int finished_ = 0;
};

using JobResults = std::vector<std::optional<absl::StatusOr<SplitOutcome>>>;

// Runs the jobs on min(threads, jobs) threads, taking them in order; after a
// failure no new job starts (those not run stay empty).
// With a budget (> 0 s), jobs of a grid point other than the defaults that
// would start after it are skipped (left empty).
JobResults RunJobs(const Dataset& dataset, const std::vector<Split>& splits,
                   const std::vector<std::vector<Split>>& folds,
                   const std::vector<std::vector<ParamMap>>& grids,
                   const std::vector<Job>& jobs, const EvalOptions& options,
                   double budget_seconds, const DetectionSteps& steps) {
  const int workers =
      std::min<int>(options.threads, static_cast<int>(jobs.size()));
  JobResults results(jobs.size());
  ProgressTracker tracker(jobs, static_cast<int>(options.engines.size()),
                          workers);
  std::atomic<size_t> next{0};
  std::atomic<bool> failed{false};
  std::mutex mu;
  const auto start = Clock::now();
  auto worker = [&] {
    for (size_t j = next++; j < jobs.size() && !failed; j = next++) {
      const Job& job = jobs[j];
      const std::string& engine = options.engines[job.engine];
      const auto job_start = Clock::now();
      if (budget_seconds > 0 && job.grid > 0 &&
          std::chrono::duration<double>(Clock::now() - start).count() >
              budget_seconds) {
        continue;
      }
      const Split& split =
          job.fold < 0 ? splits[job.split] : folds[job.split][job.fold];
      absl::StatusOr<SplitOutcome> r =
          RunJob(dataset, split, job.split, engine, grids[job.engine][job.grid],
                 options, job.fold < 0 ? steps : DetectionSteps());
      if (!r.ok()) failed = true;
      const auto now = Clock::now();
      std::lock_guard<std::mutex> lock(mu);
      const EvalProgress p = tracker.Finish(
          job, engine, std::chrono::duration<double>(now - job_start).count(),
          r.ok() ? r->train_seconds : 0,
          std::chrono::duration<double>(now - start).count());
      if (r.ok() && options.progress) options.progress(p);
      results[j] = std::move(r);
    }
  };
  std::vector<std::thread> threads;
  for (int t = 1; t < workers; ++t) threads.emplace_back(worker);
  worker();
  for (std::thread& t : threads) t.join();
  return results;
}

// Detection on every split, on up to options.threads threads; the first
// error in split order, prefixed with the split. The detections of each
// split go to `detections`.
absl::StatusOr<DetectionSummary> RunDetection(
    const Dataset& dataset, const std::vector<Split>& splits,
    const EvalOptions& options,
    std::vector<std::vector<EpisodeDetection>>* detections,
    std::vector<v1::ModelBundle>* bundles) {
  const int n = static_cast<int>(splits.size());
  std::vector<std::optional<absl::StatusOr<std::vector<EpisodeDetection>>>>
      results(n);
  std::vector<double> seconds(n, 0.0);
  bundles->assign(options.keep_bundles ? n : 0, v1::ModelBundle());
  std::atomic<int> next{0};
  auto worker = [&] {
    for (int s = next++; s < n; s = next++) {
      results[s] = DetectOnSplit(
          dataset, splits[s].train, splits[s].test,
          options.split.seed + static_cast<uint64_t>(s), options.detection,
          &seconds[s], options.keep_bundles ? &(*bundles)[s] : nullptr);
    }
  };
  std::vector<std::thread> threads;
  for (int t = 1; t < std::min(options.threads, n); ++t) {
    threads.emplace_back(worker);
  }
  worker();
  for (std::thread& t : threads) t.join();
  detections->clear();
  double total_seconds = 0;
  for (int s = 0; s < n; ++s) {
    if (!results[s]->ok()) {
      const absl::Status& st = results[s]->status();
      return absl::Status(
          st.code(),
          absl::StrCat("split ", s + 1, ", detector: ", st.message()));
    }
    detections->push_back(std::move(**results[s]));
    total_seconds += seconds[s];
  }
  return SummariseDetection(*detections, options.detection, total_seconds / n);
}

// The consensus on every split: engine e's weight ConsensusWeight of its
// chosen grid point's inner verdicts (1 without inner folds), the episode's
// cause the weighted vote of the engines' causes, each step's label the
// weighted vote of their labels. outer[s][e] is engine e's outcome on split
// s. Fills report->consensus_weights and consensus_rule.
absl::StatusOr<EngineSummary> ScoreConsensus(
    const Dataset& dataset, const std::vector<Split>& splits,
    const std::vector<std::vector<const SplitOutcome*>>& outer,
    const std::vector<std::vector<GridScore>>& chosen,
    const EvalOptions& options, EvalReport* report) {
  const int n = dataset.info.classes_size();
  const size_t engines = options.engines.size();
  report->consensus_weights.assign(engines, {});
  report->consensus_rule = options.consensus.weighted ? "weighted" : "majority";
  report->inner_folds = options.inner_folds;
  std::vector<SplitOutcome> outcomes;
  for (size_t s = 0; s < splits.size(); ++s) {
    std::vector<double> weights(engines);
    for (size_t e = 0; e < engines; ++e) {
      weights[e] = ConsensusWeight(static_cast<int>(chosen[s][e].right),
                                   static_cast<int>(chosen[s][e].total), n);
      report->consensus_weights[e].push_back(weights[e]);
    }
    SplitOutcome out;
    out.steps = ConfusionMatrix(n);
    out.cases = ConfusionMatrix(n);
    out.cases_all = ConfusionMatrix(n);
    for (size_t i = 0; i < splits[s].test.size(); ++i) {
      const Episode& episode = dataset.episodes[splits[s].test[i]];
      Labels gold;
      for (const v1::EpisodeStep& step : episode.steps) {
        gold.push_back(std::max(0, ClassIndex(dataset.info, step.label())));
      }
      std::vector<int> causes(engines), at(engines);
      for (size_t e = 0; e < engines; ++e) {
        causes[e] =
            MajorityVote(outer[s][e]->test_labels[i], n, options.verdict.vote)
                .cause;
      }
      Labels steps(gold.size());
      for (size_t t = 0; t < steps.size(); ++t) {
        for (size_t e = 0; e < engines; ++e) {
          at[e] = outer[s][e]->test_labels[i][t];
        }
        steps[t] = ConsensusCause(at, weights, n, options.consensus);
      }
      WW_RETURN_IF_ERROR(out.steps.AddLabels(gold, steps));
      const int cause = ConsensusCause(causes, weights, n, options.consensus);
      const int g = GoldCause(dataset, episode, gold, n);
      WW_RETURN_IF_ERROR(out.cases_all.Add(g, cause));
      if (g != kSafeClass) WW_RETURN_IF_ERROR(out.cases.Add(g, cause));
      out.test_labels.push_back(std::move(steps));
    }
    outcomes.push_back(std::move(out));
  }
  return SummariseEngine("consensus", n, std::move(outcomes));
}

// The first error among `results`, prefixed with its split, engine and
// fold; OK if none.
absl::Status FirstError(const std::vector<Job>& jobs, const JobResults& results,
                        const EvalOptions& options) {
  for (size_t j = 0; j < jobs.size(); ++j) {
    if (!results[j].has_value() || results[j]->ok()) continue;
    const absl::Status& s = results[j]->status();
    return absl::Status(
        s.code(),
        absl::StrCat("split ", jobs[j].split + 1, ", ",
                     options.engines[jobs[j].engine],
                     jobs[j].fold >= 0
                         ? absl::StrCat(" (inner fold ", jobs[j].fold + 1, ")")
                         : std::string(),
                     ": ", s.message()));
  }
  return absl::OkStatus();
}

}  // namespace

int GoldCause(const Dataset& dataset, const Episode& episode,
              const Labels& gold, int num_classes) {
  const int cause = ClassIndex(dataset.info, episode.info.cause());
  if (cause >= 0) return cause;
  return MajorityVote(gold, num_classes, {1, 1}).cause;
}

absl::StatusOr<SplitOutcome> ScoreOnTest(
    const Engine& engine, const Dataset& dataset, const std::vector<int>& test,
    const std::vector<LabelledSequence>& sequences, const VoteOptions& vote,
    const std::vector<std::optional<int>>* detection_steps) {
  const int n = engine.num_classes();
  if (test.size() != sequences.size()) {
    return absl::InvalidArgumentError("test episodes and sequences differ");
  }
  if (detection_steps != nullptr && detection_steps->size() != test.size()) {
    return absl::InvalidArgumentError("test episodes and detections differ");
  }
  SplitOutcome out;
  out.steps = ConfusionMatrix(n);
  out.cases = ConfusionMatrix(n);
  out.cases_all = ConfusionMatrix(n);
  for (size_t i = 0; i < test.size(); ++i) {
    const LabelledSequence& seq = sequences[i];
    absl::StatusOr<Labelling> labelled = engine.Label(seq.x);
    if (!labelled.ok()) {
      return absl::Status(
          labelled.status().code(),
          absl::StrCat("episode ", seq.id, ": ", labelled.status().message()));
    }
    WW_RETURN_IF_ERROR(out.steps.AddLabels(seq.y, labelled->labels));
    out.test_labels.push_back(labelled->labels);
    const int gold = GoldCause(dataset, dataset.episodes[test[i]], seq.y, n);
    EpisodeVerdicts& verdicts = out.verdicts.emplace_back();
    verdicts.at_end = VerdictOf(engine.name(), *labelled, n, vote);
    const int voted = verdicts.at_end.cause;
    WW_RETURN_IF_ERROR(out.cases_all.Add(gold, voted));
    if (gold != kSafeClass) WW_RETURN_IF_ERROR(out.cases.Add(gold, voted));
    const std::optional<int> detected =
        detection_steps != nullptr ? (*detection_steps)[i] : std::nullopt;
    if (!detected.has_value() || *detected < 0 ||
        *detected >= static_cast<int>(seq.x.rows())) {
      continue;
    }
    // What a session labels at its first detection: the steps so far.
    const FeatureMatrix prefix = seq.x.topRows(*detected + 1);
    absl::StatusOr<Labelling> early = engine.Label(prefix);
    if (!early.ok()) {
      return absl::Status(
          early.status().code(),
          absl::StrCat("episode ", seq.id, ": ", early.status().message()));
    }
    verdicts.at_detection = VerdictOf(engine.name(), *early, n, vote);
  }
  return out;
}

absl::StatusOr<EvalReport> RunEvaluation(const Dataset& dataset,
                                         const EvalOptions& options) {
  WW_RETURN_IF_ERROR(CheckOptions(options));
  std::vector<std::string> causes;
  for (const Episode& e : dataset.episodes) causes.push_back(e.info.cause());
  WW_ASSIGN_OR_RETURN(std::vector<Split> splits,
                      MakeSplits(causes, options.split));
  const auto start = Clock::now();
  const bool consensus = options.engines.size() >= 2;
  const size_t engines = options.engines.size();
  // Inner folds when the consensus needs weights or the engines tuning.
  std::vector<std::vector<Split>> folds(splits.size());
  if (consensus || options.tune) {
    WW_ASSIGN_OR_RETURN(folds, InnerFolds(dataset, splits, options));
  }
  // Each engine's grid: its --tune grid under the user's --param values,
  // or those values alone.
  std::vector<std::vector<ParamMap>> grids(engines);
  for (size_t e = 0; e < engines; ++e) {
    auto fixed = options.params.find(options.engines[e]);
    const ParamMap given =
        fixed != options.params.end() ? fixed->second : ParamMap{};
    grids[e] = options.tune ? FixParams(TuneGrid(options.engines[e]), given)
                            : std::vector<ParamMap>{given};
  }
  // Phase 1: every grid point of every engine on every inner fold.
  std::vector<Job> inner;
  for (int s = 0; s < static_cast<int>(splits.size()); ++s) {
    for (int e = 0; e < static_cast<int>(engines); ++e) {
      for (int g = 0; g < static_cast<int>(grids[e].size()); ++g) {
        for (int f = 0; f < static_cast<int>(folds[s].size()); ++f) {
          inner.push_back({s, e, f, g});
        }
      }
    }
  }
  JobResults inner_results =
      RunJobs(dataset, splits, folds, grids, inner, options,
              options.tune_budget_seconds, DetectionSteps());
  WW_RETURN_IF_ERROR(FirstError(inner, inner_results, options));
  // scores[s][e][g] pooled over the folds; the chosen point per (s, e).
  std::vector<std::vector<std::vector<GridScore>>> scores(splits.size());
  std::vector<std::vector<ConfusionMatrix>> fold_steps(splits.size());
  for (size_t s = 0; s < splits.size(); ++s) {
    scores[s].resize(engines);
    for (size_t e = 0; e < engines; ++e) scores[s][e].resize(grids[e].size());
  }
  std::map<std::tuple<int, int, int>, ConfusionMatrix> pooled_steps;
  for (size_t j = 0; j < inner.size(); ++j) {
    if (!inner_results[j].has_value()) continue;
    const SplitOutcome& o = **inner_results[j];
    GridScore& g = scores[inner[j].split][inner[j].engine][inner[j].grid];
    g.right += o.cases_all.Correct();
    g.total += o.cases_all.Total();
    auto [it, fresh] = pooled_steps.try_emplace(
        {inner[j].split, inner[j].engine, inner[j].grid}, o.steps);
    if (!fresh) WW_RETURN_IF_ERROR(it->second.Merge(o.steps));
  }
  for (const auto& [key, m] : pooled_steps) {
    scores[std::get<0>(key)][std::get<1>(key)][std::get<2>(key)].step_f1 =
        StepMacroF(m);
  }
  std::vector<std::vector<int>> choice(splits.size(),
                                       std::vector<int>(engines, 0));
  std::vector<std::vector<GridScore>> chosen(splits.size(),
                                             std::vector<GridScore>(engines));
  for (size_t s = 0; s < splits.size(); ++s) {
    for (size_t e = 0; e < engines; ++e) {
      choice[s][e] = ChooseGridPoint(scores[s][e]);
      chosen[s][e] = scores[s][e][choice[s][e]];
    }
  }
  // Phase 2: each engine with its chosen parameters on every split.
  std::vector<Job> jobs;
  for (int s = 0; s < static_cast<int>(splits.size()); ++s) {
    for (int e = 0; e < static_cast<int>(engines); ++e) {
      jobs.push_back({s, e, -1, choice[s][e]});
    }
  }
  // Detection first: the engines' verdicts at the first detection need its
  // step.
  std::vector<std::vector<EpisodeDetection>> detections;
  std::optional<DetectionSummary> detection;
  DetectionSteps steps;
  std::vector<v1::ModelBundle> detector_bundles;
  if (options.detection.enabled) {
    WW_ASSIGN_OR_RETURN(
        detection,
        RunDetection(dataset, splits, options, &detections, &detector_bundles));
    for (const auto& split : detections) {
      std::vector<std::optional<int>>& s = steps.emplace_back();
      for (const EpisodeDetection& d : split) s.push_back(d.first_step);
    }
  }
  JobResults results =
      RunJobs(dataset, splits, folds, grids, jobs, options, 0, steps);
  WW_RETURN_IF_ERROR(FirstError(jobs, results, options));
  EvalReport report;
  std::optional<EngineSummary> consensus_summary;
  report.data = dataset.info.name();
  report.splits = static_cast<int>(splits.size());
  report.train_fraction = options.split.train_fraction;
  report.seed = options.split.seed;
  report.stratified = options.split.stratify;
  report.classes.assign(dataset.info.classes().begin(),
                        dataset.info.classes().end());
  report.episodes = static_cast<int>(dataset.episodes.size());
  report.test_episodes = static_cast<int>(splits[0].test.size());
  for (const Split& split : splits) {
    std::vector<std::string>& ids = report.test_ids.emplace_back();
    for (int i : split.test) ids.push_back(dataset.episodes[i].info.id());
  }
  if (options.tune) {
    report.tuning.resize(engines);
    for (size_t e = 0; e < engines; ++e) {
      TuningSummary& t = report.tuning[e];
      for (const ParamMap& p : grids[e]) t.grid.push_back(FormatParams(p));
      for (size_t s = 0; s < splits.size(); ++s) {
        t.chosen.push_back(choice[s][e]);
        std::vector<double>& acc = t.inner_accuracy.emplace_back();
        for (const GridScore& g : scores[s][e]) {
          acc.push_back(g.total > 0 ? static_cast<double>(g.right) / g.total
                                    : -1.0);
        }
      }
    }
  }
  if (consensus) {
    std::vector<std::vector<const SplitOutcome*>> outer(
        splits.size(), std::vector<const SplitOutcome*>(engines, nullptr));
    for (size_t j = 0; j < jobs.size(); ++j) {
      outer[jobs[j].split][jobs[j].engine] = &**results[j];
    }
    WW_ASSIGN_OR_RETURN(
        EngineSummary summary,
        ScoreConsensus(dataset, splits, outer, chosen, options, &report));
    consensus_summary = std::move(summary);
  }
  for (size_t e = 0; e < engines; ++e) {
    std::vector<SplitOutcome> outcomes;
    for (size_t j = 0; j < jobs.size(); ++j) {
      if (jobs[j].engine == static_cast<int>(e)) {
        outcomes.push_back(std::move(**results[j]));
      }
    }
    WW_ASSIGN_OR_RETURN(EngineSummary summary,
                        SummariseEngine(options.engines[e],
                                        static_cast<int>(report.classes.size()),
                                        std::move(outcomes)));
    report.engines.push_back(std::move(summary));
  }
  report.detection = std::move(detection);
  report.detector_bundles = std::move(detector_bundles);
  // The verdict of the engines themselves (report.engines has no
  // consensus row yet), with the rule the options give.
  WW_ASSIGN_OR_RETURN(report.verdict,
                      SummariseVerdict(dataset, splits, report.engines,
                                       detections, options.verdict));
  if (consensus_summary.has_value()) {
    report.engines.push_back(std::move(*consensus_summary));
  }
  if (options.baseline.enabled) {
    WW_ASSIGN_OR_RETURN(report.baselines,
                        RunAllBaselines(dataset, splits, options.baseline));
  }
  report.wall_seconds =
      std::chrono::duration<double>(Clock::now() - start).count();
  return report;
}

}  // namespace wentwrong::eval
