// wentwrong train: trains engines on a whole data set and writes a new
// version of a model set, with each engine's training curve beside it and,
// with --detector, the anomaly detector (detector.pb) and, with --sound,
// the sound classifier (sound.pb).
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <map>
#include <numeric>
#include <optional>
#include <string>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "clients/cli/commands.h"
#include "clients/cli/detector_flags.h"
#include "clients/cli/flags.h"
#include "clients/cli/sound_training.h"
#include "engine/core/status_macros.h"
#include "engine/data/dataset.h"
#include "engine/detect/detector.h"
#include "engine/eval/tune.h"
#include "engine/identify/consensus.h"
#include "engine/identify/registry.h"
#include "engine/model/model_set.h"
#include "engine/train/curve.h"
#include "engine/train/params.h"
#include "engine/train/train.h"

namespace wentwrong::cli {
namespace {

struct TrainFlags {
  std::string data;
  std::string engine = "lstm";
  std::string out;
  std::string name = "default";
  int64_t seed = 1;
  int64_t threads = 2;
  int64_t epochs = 0;
  int64_t progress_every = 0;
  std::map<std::string, std::string> params;
  bool detector = false;
  DetectorFlags detector_flags;
  SoundFlags sound;
  bool tune = false;
  double tune_budget = 0;
  int64_t inner_folds = 0;
};

// Progress on stderr: a line rewritten in place on a terminal, else one
// line every `every` epochs (and the last).
class ProgressPrinter {
 public:
  ProgressPrinter(std::string engine, int64_t every)
      : engine_(std::move(engine)), every_(every), tty_(isatty(2) != 0) {}

  void operator()(const TrainProgress& p) const {
    const int64_t every =
        every_ > 0 ? every_ : std::max<int64_t>(1, p.epochs / 20);
    const bool last = p.epoch == p.epochs;
    if (!tty_ && !last && p.epoch % every != 0) return;
    const std::string line = absl::StrFormat(
        "%s  epoch %d/%d  loss %.4f  F %.3f  %.0f s elapsed, %.0f s left",
        engine_, p.epoch, p.epochs, p.loss, p.f1, p.elapsed_seconds,
        p.remaining_seconds);
    if (tty_) {
      std::fprintf(stderr, "\r\033[K%s%s", line.c_str(), last ? "\n" : "");
    } else {
      std::fprintf(stderr, "%s\n", line.c_str());
    }
  }

 private:
  std::string engine_;
  int64_t every_;
  bool tty_;
};

int Fail(const absl::Status& status) {
  std::fprintf(stderr, "wentwrong train: %s\n",
               std::string(status.message()).c_str());
  return 1;
}

// --epochs N goes to every engine that declares "epochs" unless --param
// sets it already.
absl::Status ApplyEpochs(int64_t epochs, std::map<std::string, ParamMap>* p) {
  if (epochs <= 0) return absl::OkStatus();
  bool used = false;
  for (auto& [engine, params] : *p) {
    absl::StatusOr<const EngineKind*> kind = FindEngineKind(engine);
    if (!kind.ok()) return kind.status();
    for (const std::string& key : train::ParamKeys(**kind)) {
      if (key != "epochs") continue;
      params.try_emplace("epochs", absl::StrCat(epochs));
      used = true;
    }
  }
  if (!used) {
    return absl::InvalidArgumentError(
        "--epochs: none of the engines trained has epochs");
  }
  return absl::OkStatus();
}

// Trains `engine` into `writer`; `trained` receives its bundle.
absl::Status TrainOne(const Dataset& dataset, const std::string& engine,
                      const TrainFlags& f, const ParamMap& params,
                      model::VersionWriter& writer, v1::ModelBundle* trained) {
  std::vector<int> all(dataset.episodes.size());
  std::iota(all.begin(), all.end(), 0);
  TrainOptions options;
  options.seed = static_cast<uint64_t>(f.seed);
  options.threads = static_cast<int>(f.threads);
  options.params = params;
  // Inner validation: the chosen parameters (--tune) and the engine's
  // consensus weight, stored in the bundle.
  std::optional<eval::TuneChoice> tuned;
  if (f.tune || f.inner_folds >= 2) {
    eval::TuneOptions tune;
    tune.folds = f.inner_folds >= 2 ? static_cast<int>(f.inner_folds) : 3;
    tune.seed = static_cast<uint64_t>(f.seed);
    tune.search = f.tune;
    tune.budget_seconds = f.tune_budget;
    absl::StatusOr<eval::TuneChoice> choice =
        eval::TuneEngine(dataset, all, engine, params, tune);
    if (!choice.ok()) {
      return absl::Status(choice.status().code(),
                          absl::StrCat("tuning: ", choice.status().message()));
    }
    for (size_t g = 0; g < choice->grid.size(); ++g) {
      const eval::GridScore& score = choice->scores[g];
      std::printf(
          "%-10s %s %-40s inner accuracy %s\n", engine.c_str(),
          static_cast<int>(g) == choice->chosen ? "*" : " ",
          eval::FormatParams(choice->grid[g]).c_str(),
          score.total > 0
              ? absl::StrFormat("%.3f (%d/%d)",
                                static_cast<double>(score.right) / score.total,
                                score.right, score.total)
                    .c_str()
              : "- (over the budget)");
    }
    options.params = choice->params;
    tuned = std::move(*choice);
  }
  options.progress = ProgressPrinter(engine, f.progress_every);
  absl::StatusOr<TrainResult> result =
      train::TrainEngine(dataset, all, engine, options);
  if (!result.ok()) {
    return absl::Status(result.status().code(),
                        absl::StrCat(engine, ": ", result.status().message()));
  }
  if (tuned.has_value()) {
    const eval::GridScore& score = tuned->scores[tuned->chosen];
    auto& metrics = *result->bundle.mutable_provenance()->mutable_metrics();
    metrics["inner_right"] = static_cast<double>(score.right);
    metrics["inner_total"] = static_cast<double>(score.total);
    metrics["consensus_weight"] = ConsensusWeight(static_cast<int>(score.right),
                                                  static_cast<int>(score.total),
                                                  dataset.info.classes_size());
    (*result->bundle.mutable_hyperparameters())["tuned"] = f.tune ? 1 : 0;
  }
  absl::Status added = writer.Add(result->bundle);
  if (!added.ok()) return added;
  *trained = result->bundle;
  if (!result->curve.empty()) {
    const auto base = writer.dir() / (engine + ".curve");
    absl::Status csv =
        train::WriteCurveCsv(base.string() + ".csv", result->curve);
    if (!csv.ok()) return csv;
    absl::Status png =
        train::WriteCurvePng(base.string() + ".png", result->curve,
                             absl::StrCat(engine, " on ", dataset.info.name()));
    if (!png.ok()) return png;
  }
  const v1::Provenance& p = result->bundle.provenance();
  std::printf(
      "%-10s %6.1f s  %u episodes  %u epochs  train F %.3f  %s\n",
      engine.c_str(), p.train_seconds(), p.train_episodes(), p.epochs(),
      p.metrics().contains("train_f1") ? p.metrics().at("train_f1") : 0.0,
      (writer.dir() / (engine + ".pb")).string().c_str());
  return absl::OkStatus();
}

detect::DetectorTrainOptions DetectorOptions(const TrainFlags& f) {
  detect::DetectorTrainOptions options;
  options.seed = static_cast<uint64_t>(f.seed);
  f.detector_flags.ApplyTo(&options);
  return options;
}

// Trains the detector on every episode and adds detector.pb.
absl::Status TrainDetectorInto(const Dataset& dataset, const TrainFlags& f,
                               model::VersionWriter& writer) {
  std::vector<int> all(dataset.episodes.size());
  std::iota(all.begin(), all.end(), 0);
  const detect::DetectorTrainOptions options = DetectorOptions(f);
  absl::StatusOr<v1::ModelBundle> bundle =
      detect::TrainDetector(dataset, all, options);
  if (!bundle.ok()) return bundle.status();
  if (absl::Status added = writer.Add(*bundle); !added.ok()) {
    return absl::Status(added.code(),
                        absl::StrCat("detector: ", added.message()));
  }
  const v1::Provenance& p = bundle->provenance();
  std::printf(
      "%-10s %6.1f s  %u episodes  train false alarms %.4f/step  %s\n",
      detect::kDetectorBundleName, p.train_seconds(), p.train_episodes(),
      p.metrics().contains("train_false_alarm_rate")
          ? p.metrics().at("train_false_alarm_rate")
          : 0.0,
      (writer.dir() / (std::string(detect::kDetectorBundleName) + ".pb"))
          .string()
          .c_str());
  return absl::OkStatus();
}

// Trains the sound classifier and adds sound.pb with the schema and
// classes of `engine_bundle` (the set's).
absl::Status TrainSoundInto(const TrainFlags& f,
                            const v1::ModelBundle& engine_bundle,
                            model::VersionWriter& writer) {
  WW_ASSIGN_OR_RETURN(
      v1::ModelBundle bundle,
      TrainSoundBundle(f.sound, static_cast<uint64_t>(f.seed), engine_bundle));
  if (absl::Status added = writer.Add(bundle); !added.ok()) {
    return absl::Status(added.code(), absl::StrCat("sound: ", added.message()));
  }
  std::printf("%-10s %6.1f s  held-out accuracy %.3f  %s\n", "sound",
              bundle.provenance().train_seconds(),
              bundle.provenance().metrics().at("holdout_accuracy"),
              (writer.dir() / "sound.pb").string().c_str());
  return absl::OkStatus();
}

void AddFlags(FlagSet& flags, TrainFlags* f) {
  flags.AddString("data", &f->data, "data set folder");
  flags.AddString("engine", &f->engine,
                  "engine name, comma-separated names, or all");
  flags.AddString("out", &f->out,
                  "model set root; writes OUT/NAME/<version>/<engine>.pb");
  flags.AddString("name", &f->name, "model set name");
  flags.AddInt("seed", &f->seed, "training seed");
  flags.AddInt("threads", &f->threads, "worker threads a trainer may use");
  flags.AddInt("epochs", &f->epochs,
               "epochs for engines that have them (0: their default)");
  flags.AddInt("progress-every", &f->progress_every,
               "without a terminal, a progress line every N epochs (0: about "
               "20 lines per engine)");
  flags.AddKeyValues("param", &f->params,
                     "engine hyper-parameter key=value, or engine.key=value "
                     "for one engine; repeatable");
  flags.AddBool("detector", &f->detector,
                "also train the anomaly detector (detector.pb) on the same "
                "episodes");
  flags.AddBool("tune", &f->tune,
                "choose each engine's parameters by inner validation on the "
                "episodes from a small grid (docs/evaluation.md); the chosen "
                "values and the engine's consensus weight go in its bundle");
  flags.AddDouble("tune-budget", &f->tune_budget,
                  "seconds an engine's grid points other than the defaults "
                  "may take (0: no limit)");
  flags.AddInt("inner-folds", &f->inner_folds,
               "inner validation folds for --tune and the consensus weights "
               "(0: 3 with --tune, none without)");
  f->detector_flags.Add(flags);
  f->sound.Add(flags);
  flags.Require("data");
  flags.Require("out");
}

void PrintHelp(const FlagSet& flags) {
  std::printf("%s", flags.Usage().c_str());
  for (const EngineKind& kind : EngineKinds()) {
    std::printf("\n%s: %s\n", kind.name.c_str(), kind.description.c_str());
    for (const std::string& line : kind.params_help) {
      std::printf("  --param %s\n", line.c_str());
    }
  }
}

// Trains every engine into a new version; removes the version on failure.
absl::Status TrainAll(const TrainFlags& f) {
  WW_ASSIGN_OR_RETURN(std::vector<std::string> engines,
                      ParseEngineList(f.engine));
  if (engines.empty()) {
    return absl::InvalidArgumentError(
        "--engine: a model set needs at least one engine");
  }
  for (size_t i = 0; i < engines.size(); ++i) {
    if (std::find(engines.begin(), engines.begin() + i, engines[i]) !=
        engines.begin() + i) {
      return absl::InvalidArgumentError(
          absl::StrCat("--engine: ", engines[i], " is named twice"));
    }
  }
  if (f.detector) {
    WW_RETURN_IF_ERROR(
        detect::ValidateDetectorTrainOptions(DetectorOptions(f)));
  }
  if (f.sound.enabled) WW_RETURN_IF_ERROR(f.sound.Validate());
  WW_ASSIGN_OR_RETURN(auto params, train::ResolveParams(f.params, engines));
  WW_RETURN_IF_ERROR(ApplyEpochs(f.epochs, &params));
  WW_ASSIGN_OR_RETURN(Dataset dataset, ReadDataset(f.data));
  WW_ASSIGN_OR_RETURN(model::VersionWriter writer,
                      model::VersionWriter::Begin(f.out, f.name));
  absl::Status s = absl::OkStatus();
  v1::ModelBundle first;
  for (size_t i = 0; i < engines.size(); ++i) {
    v1::ModelBundle trained;
    s = TrainOne(dataset, engines[i], f, params[engines[i]], writer, &trained);
    if (!s.ok()) break;
    if (i == 0) first = std::move(trained);
  }
  if (s.ok() && f.detector) {
    s = TrainDetectorInto(dataset, f, writer);
  }
  if (s.ok() && f.sound.enabled) {
    s = TrainSoundInto(f, first, writer);
  }
  if (s.ok()) s = writer.Commit();
  if (!s.ok()) {
    // An incomplete version would be skipped by readers; do not leave it.
    std::error_code ec;
    std::filesystem::remove_all(writer.dir(), ec);
    return s;
  }
  std::printf("model set %s version %s: %s\n", f.name.c_str(),
              writer.version().c_str(), writer.dir().string().c_str());
  return absl::OkStatus();
}

}  // namespace

int RunTrain(const Args& args) {
  TrainFlags f;
  FlagSet flags(
      "wentwrong train --data DIR --engine lstm|hmm|crf-lbfgs|crf-arow|forest|"
      "all "
      "--out MODELSET_DIR [--detector] [--sound] [flags]");
  AddFlags(flags, &f);
  const absl::Status parsed = flags.Parse(args);
  if (flags.help_requested()) {
    PrintHelp(flags);
    return 0;
  }
  if (!parsed.ok() || f.threads < 1 || f.inner_folds == 1 ||
      f.inner_folds < 0) {
    std::fprintf(stderr, "wentwrong train: %s\n\n%s",
                 parsed.ok() ? "--threads: at least 1; --inner-folds: 0 or at "
                               "least 2"
                             : std::string(parsed.message()).c_str(),
                 flags.Usage().c_str());
    return 2;
  }
  const absl::Status s = TrainAll(f);
  return s.ok() ? 0 : Fail(s);
}

}  // namespace wentwrong::cli
