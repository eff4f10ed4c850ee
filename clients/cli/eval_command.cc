// wentwrong eval: the paper's evaluation protocol on a data set; prints the
// table and writes report.md, results.json and heatmaps.
#include <cstdio>
#include <map>
#include <string>

#include "absl/strings/str_format.h"
#include "clients/cli/commands.h"
#include "clients/cli/flags.h"
#include "engine/data/dataset.h"
#include "engine/eval/protocol.h"
#include "engine/eval/report.h"
#include "engine/identify/registry.h"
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

}  // namespace

int RunEval(const Args& args) {
  std::string data, engines_flag = "lstm", out;
  int64_t splits = 10, seed = 1, threads = 2,
          min_steps = VoteOptions{}.min_anomaly_steps;
  double fraction = 0.8;
  bool stratify = true, quiet = false;
  std::map<std::string, std::string> params;
  FlagSet flags(
      "wentwrong eval --data DIR --engines lstm[,...]|all --out REPORT_DIR "
      "[flags]");
  flags.AddString("data", &data, "data set folder");
  flags.AddString("engines", &engines_flag,
                  "engine names, comma-separated, or all");
  flags.AddString("out", &out,
                  "report folder: report.md, results.json, heatmaps");
  flags.AddInt("splits", &splits, "random train/test splits");
  flags.AddDouble("train-fraction", &fraction,
                  "fraction of the episodes used for training");
  flags.AddInt("seed", &seed, "seed of the splits (training: seed + split)");
  flags.AddBool("stratify", &stratify,
                "split every cause on its own, so each is in every split");
  flags.AddInt("threads", &threads,
               "jobs (an engine on a split) run at once; results do not "
               "depend on it");
  flags.AddInt("vote-min-steps", &min_steps,
               "anomaly steps a cause needs to win an episode's vote");
  flags.AddKeyValues("param", &params,
                     "engine hyper-parameter key=value, or engine.key=value "
                     "for one engine; repeatable");
  flags.AddBool("quiet", &quiet, "no progress lines on stderr");
  flags.Require("data");
  flags.Require("out");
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
  if (splits < 1 || threads < 1 || min_steps < 1) {
    std::fprintf(stderr,
                 "wentwrong eval: --splits, --threads and --vote-min-steps "
                 "must be at least 1\n");
    return 2;
  }
  eval::EvalOptions options;
  absl::StatusOr<std::vector<std::string>> engines =
      ParseEngineList(engines_flag);
  if (!engines.ok()) return Fail(engines.status());
  options.engines = *engines;
  absl::StatusOr<std::map<std::string, ParamMap>> resolved =
      train::ResolveParams(params, options.engines);
  if (!resolved.ok()) return Fail(resolved.status());
  options.params = *resolved;
  options.split.splits = static_cast<int>(splits);
  options.split.train_fraction = fraction;
  options.split.seed = static_cast<uint64_t>(seed);
  options.split.stratify = stratify;
  options.threads = static_cast<int>(threads);
  options.vote.min_anomaly_steps = static_cast<int>(min_steps);
  if (!quiet) options.progress = PrintProgress;

  absl::StatusOr<Dataset> dataset = ReadDataset(data);
  if (!dataset.ok()) return Fail(dataset.status());
  absl::StatusOr<eval::EvalReport> report =
      eval::RunEvaluation(*dataset, options);
  if (!report.ok()) return Fail(report.status());
  std::printf("%s", eval::FormatTable(*report).c_str());
  if (absl::Status s = eval::WriteReport(*report, out); !s.ok()) {
    return Fail(s);
  }
  std::printf("\n%d splits in %.1f s; report in %s/report.md\n", report->splits,
              report->wall_seconds, out.c_str());
  return 0;
}

}  // namespace wentwrong::cli
