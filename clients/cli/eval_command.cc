// wentwrong eval: the paper's evaluation protocol on a data set, and the
// detection figures of the anomaly detector; prints the table and writes
// report.md, results.json and heatmaps.
#include <cstdio>
#include <filesystem>
#include <map>
#include <string>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "clients/cli/commands.h"
#include "clients/cli/detector_flags.h"
#include "clients/cli/flags.h"
#include "engine/core/status_macros.h"
#include "engine/data/dataset.h"
#include "engine/detect/detector.h"
#include "engine/detect/expectations.h"
#include "engine/eval/protocol.h"
#include "engine/eval/report.h"
#include "engine/identify/registry.h"
#include "engine/identify/verdict.h"
#include "engine/model/model_set.h"
#include "engine/train/params.h"

namespace wentwrong::cli {
namespace {

int Fail(const absl::Status& status) {
  std::fprintf(stderr, "wentwrong eval: %s\n",
               std::string(status.message()).c_str());
  return 1;
}

void PrintProgress(const eval::EvalProgress& p) {
  std::fprintf(stderr,
               "[%d/%d] split %d %s trained in %.1f s; %.0f s elapsed, about "
               "%.0f s left\n",
               p.done, p.total, p.split + 1, p.engine.c_str(), p.train_seconds,
               p.elapsed_seconds, p.remaining_seconds);
}

struct EvalFlags {
  std::string data;
  std::string engines = "lstm";
  std::string out;
  int64_t splits = 10;
  int64_t seed = 1;
  int64_t threads = 2;
  int64_t min_steps = VoteOptions{}.min_anomaly_steps;
  double fraction = 0.8;
  bool stratify = true;
  bool quiet = false;
  std::map<std::string, std::string> params;
  bool detection = true;
  bool baselines = true;
  int64_t inner_folds = eval::EvalOptions{}.inner_folds;
  std::string consensus = "weighted";
  bool tune = false;
  double tune_budget = 0;
  DetectorFlags detector_flags;
  int64_t rule_persistence = detect::ExpectationOptions{}.persistence;
  double unknown_confidence = VerdictOptions{}.unknown_confidence;
  bool require_detection = VerdictOptions{}.require_detection;
  bool engines_detect = VerdictOptions{}.engines_detect;
  std::string keep_models;
};

void AddFlags(FlagSet& flags, EvalFlags* f) {
  flags.AddString("data", &f->data, "data set folder");
  flags.AddString("engines", &f->engines,
                  "engine names, comma-separated, or all");
  flags.AddString("out", &f->out,
                  "report folder: report.md, results.json, heatmaps");
  flags.AddInt("splits", &f->splits, "random train/test splits");
  flags.AddDouble("train-fraction", &f->fraction,
                  "fraction of the episodes used for training");
  flags.AddInt("seed", &f->seed, "seed of the splits (training: seed + split)");
  flags.AddBool("stratify", &f->stratify,
                "split every cause on its own, so each is in every split");
  flags.AddInt("threads", &f->threads,
               "jobs (an engine on a split) run at once; results do not "
               "depend on it");
  flags.AddInt("vote-min-steps", &f->min_steps,
               "anomaly steps a cause needs to win an episode's vote");
  flags.AddKeyValues("param", &f->params,
                     "engine hyper-parameter key=value, or engine.key=value "
                     "for one engine; repeatable");
  flags.AddBool("detection", &f->detection,
                "also train the anomaly detector on every split and report "
                "detection rate, delay and false alarms");
  flags.AddBool("baselines", &f->baselines,
                "also train the off-the-shelf episode classifiers (normal "
                "Bayes, random trees) on every split and print them beside "
                "the engines");
  flags.AddInt("inner-folds", &f->inner_folds,
               "inner validation folds of every split's training episodes "
               "that weight each engine in the consensus (0: none, plain "
               "majority)");
  flags.AddBool("tune", &f->tune,
                "choose each engine's parameters on every split by inner "
                "validation on its training episodes, from a small grid "
                "(docs/evaluation.md)");
  flags.AddDouble("tune-budget", &f->tune_budget,
                  "seconds the inner trainings of grid points other than "
                  "the defaults may take (0: no limit)");
  flags.AddString("consensus", &f->consensus,
                  "how the engines' verdicts make the consensus: weighted "
                  "(by inner validation) or majority");
  f->detector_flags.Add(flags);
  flags.AddInt("rule-persistence", &f->rule_persistence,
               "consecutive violating steps before an expectation rule "
               "fires");
  flags.AddDouble("unknown-confidence", &f->unknown_confidence,
                  "the verdict: a detected anomaly is UNKNOWN when no "
                  "engine's confidence in its cause reaches this (as "
                  "wentwrongd's flag)");
  flags.AddBool("require-detection", &f->require_detection,
                "the verdict: an episode in which nothing was detected is "
                "safe (as wentwrongd's flag)");
  flags.AddBool("engines-detect", &f->engines_detect,
                "the verdict: with --require-detection, more than half of "
                "the engines confident of an anomaly also detect (as "
                "wentwrongd's flag)");
  flags.AddString("keep-models", &f->keep_models,
                  "also write each split's trained engines and detector as "
                  "model set eval-split-N in this folder, to serve what was "
                  "measured (empty: none)");
  flags.AddBool("quiet", &f->quiet, "no progress lines on stderr");
  flags.Require("data");
  flags.Require("out");
}

absl::StatusOr<eval::EvalOptions> MakeOptions(const EvalFlags& f) {
  eval::EvalOptions options;
  WW_ASSIGN_OR_RETURN(options.engines, ParseEngineList(f.engines));
  WW_ASSIGN_OR_RETURN(options.params,
                      train::ResolveParams(f.params, options.engines));
  options.split.splits = static_cast<int>(f.splits);
  options.split.train_fraction = f.fraction;
  options.split.seed = static_cast<uint64_t>(f.seed);
  options.split.stratify = f.stratify;
  options.threads = static_cast<int>(f.threads);
  options.verdict.vote.min_anomaly_steps = static_cast<int>(f.min_steps);
  options.verdict.unknown_confidence = f.unknown_confidence;
  options.verdict.require_detection = f.require_detection;
  options.verdict.engines_detect = f.engines_detect;
  options.keep_bundles = !f.keep_models.empty();
  options.detection.enabled = f.detection;
  options.baseline.enabled = f.baselines;
  options.inner_folds = static_cast<int>(f.inner_folds);
  options.tune = f.tune;
  options.tune_budget_seconds = f.tune_budget;
  if (f.tune && f.inner_folds < 2) {
    return absl::InvalidArgumentError(
        "--tune needs --inner-folds of 2 or more");
  }
  if (f.consensus != "weighted" && f.consensus != "majority") {
    return absl::InvalidArgumentError(absl::StrCat(
        "--consensus is \"", f.consensus, "\"; use weighted or majority"));
  }
  options.consensus.weighted = f.consensus == "weighted";
  f.detector_flags.ApplyTo(&options.detection.detector);
  options.detection.rules.persistence = static_cast<int>(f.rule_persistence);
  if (!f.quiet) options.progress = PrintProgress;
  return options;
}

// Writes split s's bundles as model set eval-split-<s+1> under `root`.
absl::Status KeepModels(const eval::EvalReport& report,
                        const std::filesystem::path& root) {
  for (int s = 0; s < report.splits; ++s) {
    WW_ASSIGN_OR_RETURN(
        model::VersionWriter writer,
        model::VersionWriter::Begin(root, absl::StrCat("eval-split-", s + 1)));
    absl::Status added = absl::OkStatus();
    for (const eval::EngineSummary& e : report.engines) {
      if (added.ok() && e.splits[s].bundle.has_value()) {
        added = writer.Add(*e.splits[s].bundle);
      }
    }
    if (added.ok() && s < static_cast<int>(report.detector_bundles.size())) {
      added = writer.Add(report.detector_bundles[s]);
    }
    if (added.ok()) added = writer.Commit();
    if (!added.ok()) {
      std::error_code ec;
      std::filesystem::remove_all(writer.dir(), ec);
      return absl::Status(added.code(),
                          absl::StrCat("--keep-models: ", added.message()));
    }
    std::printf("split %d's models: %s\n", s + 1,
                writer.dir().string().c_str());
  }
  return absl::OkStatus();
}

absl::Status Evaluate(const EvalFlags& f) {
  WW_ASSIGN_OR_RETURN(eval::EvalOptions options, MakeOptions(f));
  WW_ASSIGN_OR_RETURN(Dataset dataset, ReadDataset(f.data));
  WW_ASSIGN_OR_RETURN(eval::EvalReport report,
                      eval::RunEvaluation(dataset, options));
  std::printf("%s", eval::FormatTable(report).c_str());
  WW_RETURN_IF_ERROR(eval::WriteReport(report, f.out));
  if (!f.keep_models.empty())
    WW_RETURN_IF_ERROR(KeepModels(report, f.keep_models));
  std::printf("\n%d splits in %.1f s; report in %s/report.md\n", report.splits,
              report.wall_seconds, f.out.c_str());
  return absl::OkStatus();
}

}  // namespace

int RunEval(const Args& args) {
  EvalFlags f;
  FlagSet flags(
      "wentwrong eval --data DIR --engines lstm[,...]|all --out REPORT_DIR "
      "[flags]");
  AddFlags(flags, &f);
  const absl::Status parsed = flags.Parse(args);
  if (flags.help_requested()) {
    std::printf("%s", flags.Usage().c_str());
    return 0;
  }
  if (!parsed.ok()) {
    std::fprintf(stderr, "wentwrong eval: %s\n\n%s",
                 std::string(parsed.message()).c_str(), flags.Usage().c_str());
    return 2;
  }
  if (f.splits < 1 || f.threads < 1 || f.min_steps < 1 ||
      f.rule_persistence < 1 || f.inner_folds < 0 || f.inner_folds == 1) {
    std::fprintf(stderr,
                 "wentwrong eval: --splits, --threads, --vote-min-steps and "
                 "--rule-persistence must be at least 1, --inner-folds 0 or "
                 "at least 2\n");
    return 2;
  }
  const absl::Status s = Evaluate(f);
  return s.ok() ? 0 : Fail(s);
}

}  // namespace wentwrong::cli
