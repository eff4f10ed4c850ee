#include "engine/model/loader.h"

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "engine/core/status_macros.h"
#include "engine/identify/registry.h"

namespace wentwrong::model {

std::shared_ptr<const Engine> LoadedModelSet::Find(
    const std::string& engine) const {
  for (const auto& e : engines) {
    if (e->name() == engine) return e;
  }
  return nullptr;
}

absl::StatusOr<LoadedModelSet> LoadEngines(const ModelSetVersion& set) {
  if (set.bundles.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat(set.dir.string(), ": no bundles"));
  }
  LoadedModelSet loaded;
  loaded.name = set.name;
  loaded.version = set.version;
  loaded.dir = set.dir;
  loaded.classes.assign(set.bundles[0].classes().begin(),
                        set.bundles[0].classes().end());
  loaded.schema = set.bundles[0].schema();
  loaded.bundles = set.bundles;
  for (const v1::ModelBundle& bundle : set.bundles) {
    if (bundle.engine() == kDetectorBundleEngine) {
      loaded.detector_bundle = bundle;
      continue;
    }
    if (bundle.engine() == kSoundBundleEngine) {
      loaded.sound_bundle = bundle;
      continue;
    }
    absl::StatusOr<std::unique_ptr<Engine>> engine = LoadEngine(bundle);
    if (!engine.ok()) {
      return absl::Status(
          engine.status().code(),
          absl::StrCat((set.dir / (bundle.engine() + ".pb")).string(), ": ",
                       engine.status().message()));
    }
    loaded.engines.push_back(std::shared_ptr<const Engine>(std::move(*engine)));
  }
  if (loaded.engines.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat(set.dir.string(), ": no engine bundles"));
  }
  return loaded;
}

absl::StatusOr<LoadedModelSet> LoadModelSet(
    const std::filesystem::path& root, const std::string& name,
    const ModelSetReadOptions& options,
    std::vector<std::pair<std::string, std::string>>* skipped) {
  WW_ASSIGN_OR_RETURN(std::vector<std::string> versions,
                      ListVersions(root, name));
  std::vector<std::string> reasons;
  for (auto it = versions.rbegin(); it != versions.rend(); ++it) {
    absl::StatusOr<ModelSetVersion> set =
        ReadVersion(root / name / *it, options);
    absl::Status status = set.status();
    if (set.ok()) {
      absl::StatusOr<LoadedModelSet> loaded = LoadEngines(*set);
      if (loaded.ok()) return loaded;
      status = loaded.status();
    }
    reasons.push_back(absl::StrCat(*it, ": ", status.message()));
    if (skipped != nullptr) {
      skipped->emplace_back(*it, std::string(status.message()));
    }
  }
  return absl::NotFoundError(absl::StrCat((root / name).string(),
                                          ": no loadable version (",
                                          absl::StrJoin(reasons, "; "), ")"));
}

}  // namespace wentwrong::model
