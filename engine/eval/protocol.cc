#include "engine/eval/protocol.h"

#include <atomic>
#include <chrono>
#include <mutex>
#include <optional>
#include <thread>

#include "absl/strings/str_cat.h"
#include "engine/core/status_macros.h"
#include "engine/train/train.h"

namespace wentwrong::eval {
namespace {

using Clock = std::chrono::steady_clock;

struct Job {
  int split;
  int engine;
};

// The first detection step of every test episode of each split (empty
// without detection).
using DetectionSteps = std::vector<std::vector<std::optional<int>>>;

absl::StatusOr<SplitOutcome> RunJob(const Dataset& dataset, const Split& split,
                                    int split_index, const std::string& engine,
                                    const EvalOptions& options,
                                    const DetectionSteps& steps) {
  TrainOptions train_options;
  train_options.seed = options.split.seed + static_cast<uint64_t>(split_index);
  train_options.threads = 1;
  auto params = options.params.find(engine);
  if (params != options.params.end()) train_options.params = params->second;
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
JobResults RunJobs(const Dataset& dataset, const std::vector<Split>& splits,
                   const std::vector<Job>& jobs, const EvalOptions& options,
                   const DetectionSteps& steps) {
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
      absl::StatusOr<SplitOutcome> r =
          RunJob(dataset, splits[job.split], job.split, engine, options, steps);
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
  std::vector<Job> jobs;
  for (int s = 0; s < static_cast<int>(splits.size()); ++s) {
    for (int e = 0; e < static_cast<int>(options.engines.size()); ++e) {
      jobs.push_back({s, e});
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
  JobResults results = RunJobs(dataset, splits, jobs, options, steps);
  for (size_t j = 0; j < jobs.size(); ++j) {
    if (results[j].has_value() && !results[j]->ok()) {
      const absl::Status& s = results[j]->status();
      return absl::Status(
          s.code(),
          absl::StrCat("split ", jobs[j].split + 1, ", ",
                       options.engines[jobs[j].engine], ": ", s.message()));
    }
  }
  EvalReport report;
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
  for (size_t e = 0; e < options.engines.size(); ++e) {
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
  WW_ASSIGN_OR_RETURN(report.verdict,
                      SummariseVerdict(dataset, splits, report.engines,
                                       detections, options.verdict));
  report.wall_seconds =
      std::chrono::duration<double>(Clock::now() - start).count();
  return report;
}

}  // namespace wentwrong::eval
