// wentwrong train: trains engines on a whole data set and writes a new
// version of a model set, with each engine's training curve beside it and,
// with --detector, the anomaly detector (detector.pb) and, with --sound,
// the sound classifier (sound.pb).
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <map>
#include <numeric>
#include <string>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "clients/cli/commands.h"
#include "clients/cli/detector_flags.h"
#include "clients/cli/sound_training.h"
#include "clients/cli/train_steps.h"
#include "common/flags.h"
#include "engine/core/status_macros.h"
#include "engine/data/dataset.h"
#include "engine/detect/detector.h"
#include "engine/identify/registry.h"
#include "engine/model/model_set.h"
#include "engine/train/params.h"
#include "engine/train/train.h"
#include "nlohmann/json.hpp"

namespace wentwrong::cli {
namespace {

int Fail(const absl::Status& status) {
  std::fprintf(stderr, "wentwrong train: %s\n",
               std::string(status.message()).c_str());
  return 1;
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

// MANIFEST's "data": the folder as given (relative to where train ran), the
// set's name, the command that made it, its episode count and the hash the
// bundles record.
std::string TrainingDataJson(const std::string& dir, const Dataset& dataset) {
  std::vector<int> all(dataset.episodes.size());
  std::iota(all.begin(), all.end(), 0);
  nlohmann::ordered_json json;
  json["path"] = dir;
  json["name"] = dataset.info.name();
  json["source"] = dataset.info.source();
  json["episodes"] = dataset.episodes.size();
  json["hash"] = train::HashEpisodes(dataset, all);
  return json.dump(-1, ' ', false,
                   nlohmann::ordered_json::error_handler_t::replace);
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
  // What the version was trained on, so that `wentwrong promote` can train
  // on it again (docs/store.md, "Promote").
  WW_RETURN_IF_ERROR(
      writer.SetField("data", TrainingDataJson(f.data, dataset)));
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
