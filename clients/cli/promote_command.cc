// wentwrong promote: retrains a served model set on its training data plus
// the labelled fleet episodes of an episode store, scores the candidate and
// the served version on the same held-out labelled episodes, and writes the
// candidate as the set's new version only when it is not worse
// (docs/store.md, "Promote").
#include <stdlib.h>

#include <cstdio>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "clients/cli/commands.h"
#include "clients/cli/promote_eval.h"
#include "clients/cli/train_steps.h"
#include "common/flags.h"
#include "engine/core/status_macros.h"
#include "engine/detect/detector.h"
#include "engine/model/loader.h"
#include "engine/train/params.h"
#include "engine/train/train.h"
#include "nlohmann/json.hpp"
#include "service/store/export.h"

namespace wentwrong::cli {
namespace {

namespace fs = std::filesystem;
using Json = nlohmann::ordered_json;

constexpr char kUsage[] =
    "wentwrong promote --store URL --models DIR --model-set NAME [--data DIR] "
    "[--holdout-every K] [--min-holdout N] [--param k=v] [--dry-run]";
// Exit status when the candidate was worse and nothing was written.
constexpr int kNotPromoted = 3;

struct PromoteFlags {
  std::string store;
  std::string models;
  std::string model_set = "default";
  std::string data;
  int64_t holdout_every = 2;
  int64_t min_holdout = 10;
  bool dry_run = false;
  TrainFlags train;  // seed, threads, epochs, params, inner folds
};

std::string Dump(const Json& json) {
  return json.dump(-1, ' ', false, Json::error_handler_t::replace);
}

// The served version's training data: --data, else MANIFEST's "data".path;
// checked against the hash MANIFEST records. `record` receives the
// MANIFEST's "data" (or one made for --data).
absl::StatusOr<Dataset> ReadTrainingData(const PromoteFlags& f,
                                         const model::ModelSetVersion& served,
                                         Json* record) {
  Json recorded;
  if (auto it = served.fields.find("data"); it != served.fields.end()) {
    recorded = Json::parse(it->second, nullptr, false);
  }
  std::string path = f.data;
  if (path.empty()) {
    if (!recorded.is_object() || !recorded.contains("path") ||
        !recorded["path"].is_string()) {
      return absl::FailedPreconditionError(absl::StrCat(
          served.dir.string(),
          ": MANIFEST does not say what the version was trained on (trained "
          "before wentwrong train recorded it): pass --data DIR"));
    }
    path = recorded["path"].get<std::string>();
  }
  absl::StatusOr<Dataset> base = ReadDataset(path);
  if (!base.ok()) {
    return absl::Status(base.status().code(),
                        absl::StrCat("the served set's training data ", path,
                                     ": ", base.status().message()));
  }
  std::vector<int> all(base->episodes.size());
  for (size_t i = 0; i < all.size(); ++i) all[i] = static_cast<int>(i);
  const std::string hash = train::HashEpisodes(*base, all);
  if (recorded.is_object() && recorded.contains("hash") &&
      recorded["hash"].is_string() && recorded["hash"] != hash) {
    const std::string message = absl::StrCat(
        path, " is not the data ", served.version, " was trained on (hash ",
        hash, ", MANIFEST says ", recorded["hash"].get<std::string>(), ")");
    if (f.data.empty()) return absl::FailedPreconditionError(message);
    std::printf("note: %s; training on it as --data says\n", message.c_str());
  }
  *record = recorded.is_object() ? recorded : Json::object();
  (*record)["path"] = path;
  (*record)["name"] = base->info.name();
  (*record)["source"] = base->info.source();
  (*record)["episodes"] = base->episodes.size();
  (*record)["hash"] = hash;
  return base;
}

// Each engine's parameters: those its served bundle records, then --param.
absl::StatusOr<std::map<std::string, ParamMap>> EngineParams(
    const model::LoadedModelSet& served, const TrainFlags& f) {
  std::vector<std::string> engines;
  for (const auto& engine : served.engines) engines.push_back(engine->name());
  WW_ASSIGN_OR_RETURN(auto given, train::ResolveParams(f.params, engines));
  std::map<std::string, ParamMap> params;
  for (const v1::ModelBundle& b : served.bundles) {
    absl::StatusOr<const EngineKind*> kind = FindEngineKind(b.engine());
    if (!kind.ok()) continue;  // the detector, the sound classifier
    ParamMap& p = params[b.engine()];
    for (const std::string& key : train::ParamKeys(**kind)) {
      auto it = b.hyperparameters().find(key);
      if (it != b.hyperparameters().end()) {
        p[key] = absl::StrFormat("%.17g", it->second);
      }
    }
    for (const auto& [key, value] : given[b.engine()]) p[key] = value;
  }
  WW_RETURN_IF_ERROR(ApplyEpochs(f.epochs, &params));
  return params;
}

// Trains the candidate into `writer`: every engine of the served set in its
// order, the detector when it has one, its sound classifier carried over
// (it does not learn from episodes) with the candidate's classes.
absl::Status TrainCandidate(const Dataset& data,
                            const model::LoadedModelSet& served,
                            const PromoteFlags& f,
                            model::VersionWriter& writer) {
  WW_ASSIGN_OR_RETURN(auto params, EngineParams(served, f.train));
  v1::ModelBundle first;
  for (const auto& engine : served.engines) {
    v1::ModelBundle trained;
    WW_RETURN_IF_ERROR(TrainOne(data, engine->name(), f.train,
                                params[engine->name()], writer, &trained));
    if (first.engine().empty()) first = std::move(trained);
  }
  if (served.detector_bundle.has_value()) {
    WW_RETURN_IF_ERROR(TrainDetectorInto(data, f.train, writer));
  }
  if (served.sound_bundle.has_value()) {
    v1::ModelBundle sound = *served.sound_bundle;
    *sound.mutable_classes() = first.classes();
    *sound.mutable_schema() = first.schema();
    WW_RETURN_IF_ERROR(writer.Add(sound));
  }
  return absl::OkStatus();
}

// Copies the committed candidate in `from` into a new version of the set
// under --models, with the figures in its MANIFEST.
absl::StatusOr<model::VersionWriter> WriteVersion(
    const model::ModelSetVersion& candidate, const PromoteFlags& f,
    const Json& data, const Json& promotion) {
  WW_ASSIGN_OR_RETURN(model::VersionWriter writer,
                      model::VersionWriter::Begin(f.models, f.model_set));
  absl::Status s = absl::OkStatus();
  for (const v1::ModelBundle& b : candidate.bundles) {
    if (s.ok()) s = writer.Add(b);
  }
  std::error_code ec;
  for (const fs::directory_entry& e :
       fs::directory_iterator(candidate.dir, ec)) {
    const std::string name = e.path().filename().string();
    if (s.ok() && name.find(".curve.") != std::string::npos) {
      fs::copy_file(e.path(), writer.dir() / name, ec);
      if (ec) s = absl::InternalError(absl::StrCat(name, ": ", ec.message()));
    }
  }
  if (s.ok()) s = writer.SetField("data", Dump(data));
  if (s.ok()) s = writer.SetField("promotion", Dump(promotion));
  if (s.ok()) s = writer.Commit();
  if (!s.ok()) {
    fs::remove_all(writer.dir(), ec);
    return s;
  }
  return writer;
}

std::string StoreName(const std::string& url) {
  return url.rfind("sqlite:", 0) == 0 ? url : "the PostgreSQL store";
}

absl::StatusOr<int> Promote(const PromoteFlags& f, const fs::path& scratch) {
  // The served version, as wentwrongd would load it.
  absl::StatusOr<model::LoadedModelSet> loaded =
      model::LoadModelSet(f.models, f.model_set);
  if (!loaded.ok()) {
    return absl::Status(
        loaded.status().code(),
        absl::StrCat("--model-set ", f.model_set, " in ", f.models, ": ",
                     loaded.status().message()));
  }
  WW_ASSIGN_OR_RETURN(model::ModelSetVersion served_version,
                      model::ReadVersion(loaded->dir));
  std::vector<std::string> parts;
  for (const v1::ModelBundle& b : loaded->bundles) parts.push_back(b.engine());
  std::printf("== served: %s version %s (%s)\n", f.model_set.c_str(),
              loaded->version.c_str(), absl::StrJoin(parts, ", ").c_str());
  Json data;
  WW_ASSIGN_OR_RETURN(Dataset base, ReadTrainingData(f, served_version, &data));
  std::printf("== its training data: %s (%zu episodes, %s)\n",
              data["path"].get<std::string>().c_str(), base.episodes.size(),
              data["hash"].get<std::string>().c_str());

  // The labelled fleet episodes.
  absl::StatusOr<std::unique_ptr<store::EpisodeStore>> opened =
      store::OpenEpisodeStore(f.store);
  if (!opened.ok()) {
    return absl::Status(opened.status().code(),
                        absl::StrCat("--store ", StoreName(f.store), ": ",
                                     opened.status().message()));
  }
  store::ExportOptions options;
  options.labelled_only = true;
  absl::StatusOr<store::ExportResult> fleet =
      store::ExportEpisodes(**opened, options);
  if (!fleet.ok()) {
    return absl::Status(fleet.status().code(),
                        absl::StrCat("--store ", StoreName(f.store), ": ",
                                     fleet.status().message()));
  }
  for (const std::string& line : fleet->skipped) {
    std::printf("left out %s\n", line.c_str());
  }
  const FleetSplit split =
      SplitFleet(fleet->dataset, static_cast<int>(f.holdout_every));
  std::printf(
      "== fleet: %zu labelled episodes; 1 in %lld of each cause held out: "
      "%zu held out, %zu to train on\n",
      fleet->dataset.episodes.size(), static_cast<long long>(f.holdout_every),
      split.held_out.size(), split.train.size());
  if (static_cast<int64_t>(split.held_out.size()) < f.min_holdout) {
    return absl::FailedPreconditionError(absl::StrFormat(
        "%zu labelled episodes held out (of %zu labelled, 1 in %lld of "
        "each cause), --min-holdout wants at least %lld: label more "
        "episodes or lower --min-holdout",
        split.held_out.size(), fleet->dataset.episodes.size(),
        static_cast<long long>(f.holdout_every),
        static_cast<long long>(f.min_holdout)));
  }
  WW_ASSIGN_OR_RETURN(Dataset train_data,
                      MergeTrainingData(base, fleet->dataset, split.train));
  std::printf("== training the candidate on %zu + %zu episodes, classes %s\n",
              base.episodes.size(), split.train.size(),
              absl::StrJoin(train_data.info.classes(), " ").c_str());
  WW_ASSIGN_OR_RETURN(model::VersionWriter staging,
                      model::VersionWriter::Begin(scratch, f.model_set));
  WW_RETURN_IF_ERROR(TrainCandidate(train_data, *loaded, f, staging));
  WW_RETURN_IF_ERROR(staging.Commit());

  // Both sides on the same held-out episodes.
  WW_ASSIGN_OR_RETURN(model::LoadedModelSet candidate_set,
                      model::LoadModelSet(scratch, f.model_set));
  WW_ASSIGN_OR_RETURN(model::ModelSetVersion candidate_version,
                      model::ReadVersion(candidate_set.dir));
  WW_ASSIGN_OR_RETURN(auto served_models,
                      service::ServingModelSet::Create(*std::move(loaded)));
  WW_ASSIGN_OR_RETURN(auto candidate_models, service::ServingModelSet::Create(
                                                 std::move(candidate_set)));
  const service::SessionOptions session;
  const HoldoutScore served =
      ScoreHoldout(fleet->dataset, split.held_out, served_models, session);
  const HoldoutScore candidate =
      ScoreHoldout(fleet->dataset, split.held_out, candidate_models, session);
  std::printf("== held-out episodes: truth, served, candidate\n");
  for (size_t k = 0; k < split.held_out.size(); ++k) {
    const Episode& e = fleet->dataset.episodes[split.held_out[k]];
    std::printf("%-32s %-8s %-8s %s\n", e.info.id().c_str(),
                e.info.cause().c_str(), served.answers[k].c_str(),
                candidate.answers[k].c_str());
  }
  std::printf("== served    %s: %s\n", served_version.version.c_str(),
              served.Line().c_str());
  std::printf("== candidate %*s: %s\n",
              static_cast<int>(served_version.version.size()), "",
              candidate.Line().c_str());
  const bool better = candidate.accuracy() >= served.accuracy();
  if (!better || f.dry_run) {
    std::printf("== not promoted: %s; nothing written\n",
                !better
                    ? absl::StrFormat("the candidate (%.3f) is worse than the "
                                      "served version (%.3f) on the held-out "
                                      "episodes",
                                      candidate.accuracy(), served.accuracy())
                          .c_str()
                    : "--dry-run");
    return better ? 0 : kNotPromoted;
  }
  Json promotion;
  promotion["criterion"] =
      "episode accuracy of the consensus answer at End on the held-out "
      "labelled fleet episodes; promoted when the candidate's is not lower";
  promotion["served_version"] = served_version.version;
  promotion["served"] = Json::parse(served.Json());
  promotion["candidate"] = Json::parse(candidate.Json());
  promotion["holdout_every"] = f.holdout_every;
  promotion["held_out"] = Json::array();
  for (int i : split.held_out) {
    promotion["held_out"].push_back(fleet->dataset.episodes[i].info.id());
  }
  promotion["fleet_train_episodes"] = split.train.size();
  promotion["classes"] = train_data.info.classes();
  WW_ASSIGN_OR_RETURN(model::VersionWriter written,
                      WriteVersion(candidate_version, f, data, promotion));
  std::printf(
      "== promoted: %s version %s (candidate %.3f >= served %.3f): %s\n",
      f.model_set.c_str(), written.version().c_str(), candidate.accuracy(),
      served.accuracy(), written.dir().string().c_str());
  return 0;
}

}  // namespace

int RunPromote(const Args& args) {
  // Its lines interleave with the trainers' progress on stderr.
  std::setvbuf(stdout, nullptr, _IOLBF, 0);
  PromoteFlags f;
  FlagSet flags(kUsage);
  flags.AddString("store", &f.store,
                  "the episode store: sqlite:PATH or postgresql://...");
  flags.AddString("models", &f.models,
                  "model set root wentwrongd serves (--models)");
  flags.AddString("model-set", &f.model_set, "the served set to retrain");
  flags.AddString("data", &f.data,
                  "the served set's training data (default: the folder its "
                  "MANIFEST records)");
  flags.AddInt("holdout-every", &f.holdout_every,
               "hold out every Kth labelled episode of each cause, in record "
               "order, for the comparison (>= 2)");
  flags.AddInt("min-holdout", &f.min_holdout,
               "refuse with fewer held-out episodes than this (>= 1)");
  flags.AddBool("dry-run", &f.dry_run,
                "train and compare, but write no version");
  flags.AddInt("seed", &f.train.seed, "training seed");
  flags.AddInt("threads", &f.train.threads, "worker threads a trainer may use");
  flags.AddInt("epochs", &f.train.epochs,
               "epochs for engines that have them (0: the served bundles')");
  flags.AddKeyValues("param", &f.train.params,
                     "engine hyper-parameter key=value or engine.key=value, "
                     "over the served bundles' (repeatable)");
  flags.AddInt("inner-folds", &f.train.inner_folds,
               "inner validation folds for the consensus weights (0: none, "
               "plain majority)");
  f.train.progress_every = 1000000;  // the last epoch's line only
  flags.Require("store");
  flags.Require("models");
  absl::Status parsed = flags.Parse(args);
  if (flags.help_requested()) {
    std::printf("%s", flags.Usage().c_str());
    return 0;
  }
  if (parsed.ok() && f.holdout_every < 2) {
    parsed = absl::InvalidArgumentError("--holdout-every: at least 2");
  }
  if (parsed.ok() && f.min_holdout < 1) {
    parsed = absl::InvalidArgumentError("--min-holdout: at least 1");
  }
  if (parsed.ok() && (f.train.threads < 1 || f.train.inner_folds == 1 ||
                      f.train.inner_folds < 0)) {
    parsed = absl::InvalidArgumentError(
        "--threads: at least 1; --inner-folds: 0 or at least 2");
  }
  if (parsed.ok()) {
    absl::Status url = store::CheckStoreUrl(f.store);
    if (!url.ok()) parsed = url;
  }
  if (!parsed.ok()) {
    std::fprintf(stderr, "wentwrong promote: %s\n\n%s",
                 std::string(parsed.message()).c_str(), flags.Usage().c_str());
    return 2;
  }
  // The candidate is trained and scored in a scratch folder ($TMPDIR).
  std::error_code ec;
  std::string scratch_pattern =
      (fs::temp_directory_path(ec) / "wentwrong-promote.XXXXXX").string();
  if (ec || mkdtemp(scratch_pattern.data()) == nullptr) {
    std::fprintf(stderr, "wentwrong promote: cannot make a scratch folder\n");
    return 1;
  }
  const fs::path scratch = scratch_pattern;
  absl::StatusOr<int> status = Promote(f, scratch);
  fs::remove_all(scratch, ec);
  if (!status.ok()) {
    std::fprintf(stderr, "wentwrong promote: %s\n",
                 std::string(status.status().message()).c_str());
    return 1;
  }
  return *status;
}

}  // namespace wentwrong::cli
