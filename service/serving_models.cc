#include "service/serving_models.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "engine/core/quote.h"
#include "engine/model/clock.h"

namespace wentwrong::service {
namespace {

// "<dir>/<engine>.pb", the name errors give a bundle.
std::string BundleName(const model::LoadedModelSet& set,
                       const std::string& engine) {
  return (set.dir / (engine + ".pb")).string();
}

absl::Status Invalid(const std::string& bundle, absl::string_view message) {
  return absl::InvalidArgumentError(absl::StrCat(bundle, ": ", message));
}

v1::ModelSetSummary Summarise(const model::LoadedModelSet& set,
                              bool nominal_detector) {
  v1::ModelSetSummary summary;
  summary.set_name(set.name);
  summary.set_version(set.version);
  for (const std::string& c : set.classes) summary.add_classes(c);
  for (const v1::ModelBundle& bundle : set.bundles) {
    if (bundle.engine() == model::kDetectorBundleEngine ||
        bundle.engine() == model::kSoundBundleEngine) {
      continue;
    }
    v1::EngineSummary* e = summary.add_engines();
    e->set_engine(bundle.engine());
    e->set_created_at(bundle.provenance().created_at());
    e->set_train_episodes(bundle.provenance().train_episodes());
    e->set_data_hash(bundle.provenance().data_hash());
    *e->mutable_metrics() = bundle.provenance().metrics();
  }
  summary.set_nominal_detector(nominal_detector);
  summary.set_loaded_at(model::FormatRfc3339(std::chrono::system_clock::now()));
  return summary;
}

// The model set folders under `root`, sorted; a listing error joins
// `failures`.
std::vector<std::string> SetNames(const std::filesystem::path& root,
                                  std::vector<std::string>* failures) {
  std::vector<std::string> names;
  std::error_code ec;
  for (const auto& entry : std::filesystem::directory_iterator(root, ec)) {
    const std::string name = entry.path().filename().string();
    if (name.empty() || name[0] == '.' || !entry.is_directory()) continue;
    names.push_back(name);
  }
  if (ec) failures->push_back(absl::StrCat(root.string(), ": ", ec.message()));
  std::sort(names.begin(), names.end());
  return names;
}

}  // namespace

absl::StatusOr<std::shared_ptr<const ServingModelSet>> ServingModelSet::Create(
    model::LoadedModelSet set) {
  if (set.engines.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat(set.dir.string(), ": no engine bundles"));
  }
  auto serving = std::make_shared<ServingModelSet>();
  const std::string first = BundleName(set, set.engines[0]->name());
  absl::StatusOr<std::unique_ptr<FeatureEncoder>> encoder =
      FeatureEncoder::Create(set.schema);
  if (!encoder.ok()) return Invalid(first, encoder.status().message());
  for (const auto& engine : set.engines) {
    if (engine->num_features() != (*encoder)->size()) {
      return Invalid(
          BundleName(set, engine->name()),
          absl::StrCat("the engine reads ", engine->num_features(),
                       " features but the schema has ", (*encoder)->size()));
    }
    if (engine->classes() != set.classes) {
      return Invalid(
          BundleName(set, engine->name()),
          absl::StrCat("classes ", absl::StrJoin(engine->classes(), ","),
                       " differ from the set's ",
                       absl::StrJoin(set.classes, ",")));
    }
    serving->consensus_weights[engine->name()] = 1.0;
  }
  for (const v1::ModelBundle& bundle : set.bundles) {
    const auto& metrics = bundle.provenance().metrics();
    auto w = metrics.find("consensus_weight");
    if (w == metrics.end() ||
        !serving->consensus_weights.contains(bundle.engine())) {
      continue;
    }
    if (!std::isfinite(w->second) || w->second < 0) {
      return Invalid(BundleName(set, bundle.engine()),
                     absl::StrCat("provenance.metrics[\"consensus_weight\"] "
                                  "is ",
                                  w->second, "; it must be finite and >= 0"));
    }
    serving->consensus_weights[bundle.engine()] = w->second;
  }
  if (set.detector_bundle.has_value()) {
    const std::string name = BundleName(set, model::kDetectorBundleEngine);
    absl::StatusOr<std::unique_ptr<detect::NominalDetector>> detector =
        detect::NominalDetector::Load(*set.detector_bundle);
    if (!detector.ok()) return Invalid(name, detector.status().message());
    if ((*detector)->num_features() != (*encoder)->size()) {
      return Invalid(
          name,
          absl::StrCat("the detector reads ", (*detector)->num_features(),
                       " features but the schema has ", (*encoder)->size()));
    }
    serving->detector = std::move(*detector);
  }
  if (set.sound_bundle.has_value()) {
    absl::StatusOr<std::unique_ptr<fusion::SoundClassifier>> sound =
        fusion::SoundClassifier::FromBundle(*set.sound_bundle);
    if (!sound.ok()) {
      return Invalid(BundleName(set, model::kSoundBundleEngine),
                     sound.status().message());
    }
    serving->sound = std::move(*sound);
  }
  serving->encoder = std::move(*encoder);
  serving->summary = Summarise(set, serving->detector != nullptr);
  serving->set = std::move(set);
  return std::shared_ptr<const ServingModelSet>(std::move(serving));
}

ModelRegistry::ModelRegistry(ModelRegistryOptions options)
    : options_(std::move(options)) {}

namespace {

// A version read from its folder, built for serving.
absl::StatusOr<std::shared_ptr<const ServingModelSet>> Build(
    const model::ModelSetVersion& read) {
  absl::StatusOr<model::LoadedModelSet> loaded = model::LoadEngines(read);
  if (!loaded.ok()) return loaded.status();
  return ServingModelSet::Create(*std::move(loaded));
}

// Version `version` of root/name, built for serving.
absl::StatusOr<std::shared_ptr<const ServingModelSet>> LoadVersion(
    const ModelRegistryOptions& options, const std::string& name,
    const std::string& version) {
  absl::StatusOr<model::ModelSetVersion> read =
      model::ReadVersion(options.root / name / version, options.read);
  if (!read.ok()) return read.status();
  return Build(*read);
}

}  // namespace

std::optional<std::filesystem::file_time_type> ModelRegistry::ManifestTime(
    const std::string& set, const std::string& version) const {
  std::error_code ec;
  const std::filesystem::file_time_type time = std::filesystem::last_write_time(
      options_.root / set / version / model::kManifestFile, ec);
  if (ec) return std::nullopt;
  return time;
}

std::optional<ModelRegistry::Verdict> ModelRegistry::Cached(
    const std::string& set, const std::string& version,
    std::filesystem::file_time_type time) const {
  std::lock_guard<std::mutex> lock(mu_);
  const auto s = verdicts_.find(set);
  if (s == verdicts_.end()) return std::nullopt;
  const auto v = s->second.find(version);
  if (v == s->second.end() || v->second.manifest_time != time) {
    return std::nullopt;
  }
  return v->second;
}

void ModelRegistry::Remember(const std::string& set, const std::string& version,
                             Verdict verdict) const {
  std::lock_guard<std::mutex> lock(mu_);
  verdicts_[set][version] = std::move(verdict);
}

std::shared_ptr<const ServingModelSet> ModelRegistry::LoadNewer(
    const std::string& name, const std::string& served,
    std::vector<VersionOutcome>* outcomes, bool* newest_failed,
    std::vector<std::string>* failures) const {
  absl::StatusOr<std::vector<std::string>> versions =
      model::ListVersions(options_.root, name);
  if (!versions.ok()) {
    failures->push_back(absl::StrCat(name, ": ", versions.status().message()));
    *newest_failed = true;
    return nullptr;
  }
  bool newest = true;  // no complete version above this one
  bool any_new_failure = false;
  // Cheap when nothing changed: version names sort oldest first.
  for (auto v = versions->rbegin(); v != versions->rend() && *v > served; ++v) {
    const std::optional<std::filesystem::file_time_type> time =
        ManifestTime(name, *v);
    if (!time.has_value()) continue;  // incomplete: still being written
    if (std::optional<Verdict> known = Cached(name, *v, *time);
        known.has_value() && !known->reason.empty()) {
      newest = false;  // damaged, and reported when it was found
      continue;
    }
    absl::StatusOr<model::ModelSetVersion> read =
        model::ReadVersion(options_.root / name / *v, options_.read);
    if (!read.ok() &&
        read.status().code() == absl::StatusCode::kFailedPrecondition) {
      continue;  // incomplete after all (MANIFEST went away)
    }
    absl::StatusOr<std::shared_ptr<const ServingModelSet>> serving =
        read.ok() ? Build(*read) : read.status();
    if (serving.ok()) {
      *newest_failed = false;  // a newer version is served: no failure
      Remember(name, *v, {*time, ""});
      outcomes->push_back({name, *v, true, ""});
      return *std::move(serving);
    }
    std::string reason(serving.status().message());
    if (reason.empty()) reason = serving.status().ToString();
    Remember(name, *v, {*time, reason});
    outcomes->push_back({name, *v, false, reason});
    failures->push_back(
        absl::StrCat(name, " version ", *v, ": ", reason,
                     served.empty() ? "" : "; serving " + served));
    any_new_failure = true;
    if (newest) *newest_failed = true;
    newest = false;
  }
  if (served.empty()) {
    // Not served at all: a failure every time, whatever was reported.
    if (!any_new_failure) {
      failures->push_back(absl::StrCat(name, ": no version that loads"));
    }
    *newest_failed = true;
  }
  return nullptr;
}

absl::Status ModelRegistry::Reload(std::vector<VersionOutcome>* outcomes) {
  std::vector<VersionOutcome> met;
  // What went wrong, newly: versions found damaged, sets not listed.
  std::vector<std::string> failures;
  const std::vector<std::string> names = SetNames(options_.root, &failures);
  bool failed = !failures.empty();  // the root could not be listed
  bool swapped = false;
  for (const std::string& name : names) {
    std::string served;  // the version served now, if any
    {
      std::lock_guard<std::mutex> lock(mu_);
      auto it = sets_.find(name);
      if (it != sets_.end()) served = it->second->set.version;
    }
    bool newest_failed = false;
    std::shared_ptr<const ServingModelSet> newer =
        LoadNewer(name, served, &met, &newest_failed, &failures);
    failed = failed || newest_failed;
    if (newer == nullptr) continue;
    std::lock_guard<std::mutex> lock(mu_);
    sets_[name] = std::move(newer);
    swapped = true;
  }
  if (outcomes != nullptr) {
    outcomes->insert(outcomes->end(), met.begin(), met.end());
  }
  std::lock_guard<std::mutex> lock(mu_);
  if (swapped) ++reloads_;
  if (failed) ++failed_reloads_;
  if (sets_.count(options_.default_name) == 0) {
    return absl::FailedPreconditionError(absl::StrCat(
        "the default model set \"", options_.default_name,
        "\" is not loaded from ", options_.root.string(),
        failures.empty() ? "" : ": ", absl::StrJoin(failures, "; ")));
  }
  if (failed) {
    return absl::UnavailableError(
        absl::StrCat("model reload: ", absl::StrJoin(failures, "; ")));
  }
  return absl::OkStatus();
}

bool ModelRegistry::Loadable(const std::string& set, const std::string& version,
                             std::string* damage) const {
  {
    std::lock_guard<std::mutex> lock(mu_);
    const auto kept = older_.find(set);
    if (kept != older_.end() && kept->second.count(version) > 0) return true;
  }
  const std::optional<std::filesystem::file_time_type> time =
      ManifestTime(set, version);
  if (!time.has_value()) {
    *damage = absl::StrCat("is incomplete (no ", model::kManifestFile, ")");
    return false;
  }
  std::optional<Verdict> verdict = Cached(set, version, *time);
  if (!verdict.has_value()) {
    absl::StatusOr<model::ModelSetVersion> read =
        model::ReadVersion(options_.root / set / version, options_.read);
    verdict =
        Verdict{*time, read.ok() ? "" : std::string(read.status().message())};
    if (!read.ok() && verdict->reason.empty()) verdict->reason = "damaged";
    Remember(set, version, *verdict);
  }
  *damage = verdict->reason;
  return verdict->reason.empty();
}

absl::StatusOr<std::shared_ptr<const ServingModelSet>> ModelRegistry::Find(
    const std::string& name) const {
  const std::string& wanted = name.empty() ? options_.default_name : name;
  std::lock_guard<std::mutex> lock(mu_);
  auto it = sets_.find(wanted);
  if (it != sets_.end()) return it->second;
  std::vector<std::string> served;
  for (const auto& [n, s] : sets_) served.push_back(n);
  return absl::NotFoundError(absl::StrCat(
      "model set ", QuoteClient(wanted), " is not served (served: ",
      served.empty() ? "none" : absl::StrJoin(served, ", "), ")"));
}

absl::StatusOr<std::shared_ptr<const ServingModelSet>>
ModelRegistry::FindVersion(const std::string& name,
                           const std::string& version) const {
  absl::StatusOr<std::shared_ptr<const ServingModelSet>> served = Find(name);
  if (!served.ok()) return served.status();
  const std::string& current = (*served)->set.version;
  if (version == current) return served;
  const std::string& set_name = (*served)->set.name;
  const auto refuse = [&](absl::string_view why) {
    const std::string quoted = QuoteClient(version);
    return absl::FailedPreconditionError(absl::StrCat(
        "cannot resume: start.options.resume.model_version is ", quoted,
        " but model set ", set_name, " is served at version ", current,
        " here, whose answers could differ, and ", quoted, " ", why,
        "; start the episode anew"));
  };
  // The versions a resume may ask for: the newest resume_versions that
  // load before the served one (incomplete and damaged ones do not count).
  // Checking the name against the folder's listing also keeps a client's
  // string out of any path.
  absl::StatusOr<std::vector<std::string>> versions =
      model::ListVersions(options_.root, set_name);
  if (!versions.ok()) {
    return refuse(
        absl::StrCat("cannot be looked for: ", versions.status().message()));
  }
  std::vector<std::string> eligible;
  std::string wanted_damage;  // why `version` does not load, if met
  for (auto v = versions->rbegin();
       v != versions->rend() && eligible.size() < options_.resume_versions;
       ++v) {
    if (!(*v < current)) continue;
    std::string damage;
    if (Loadable(set_name, *v, &damage)) {
      eligible.push_back(*v);
    } else if (*v == version) {
      wanted_damage = damage;
    }
  }
  if (std::find(eligible.begin(), eligible.end(), version) == eligible.end()) {
    if (!wanted_damage.empty()) {
      return refuse(absl::StrCat("does not load: ", wanted_damage));
    }
    return refuse(absl::StrCat("is not one of the ", options_.resume_versions,
                               " versions that load before it in the model "
                               "folder (--resume-versions)"));
  }
  {
    std::lock_guard<std::mutex> lock(mu_);
    auto& kept = older_[set_name];
    for (auto it = kept.begin(); it != kept.end();) {
      const bool still = std::find(eligible.begin(), eligible.end(),
                                   it->first) != eligible.end();
      it = still ? std::next(it) : kept.erase(it);
    }
    auto found = kept.find(version);
    if (found != kept.end()) return found->second;
  }
  // Loaded outside the lock; two resumes racing both load, the first kept.
  absl::StatusOr<std::shared_ptr<const ServingModelSet>> loaded =
      LoadVersion(options_, set_name, version);
  if (!loaded.ok()) {
    if (std::optional<std::filesystem::file_time_type> time =
            ManifestTime(set_name, version)) {
      Remember(set_name, version,
               {*time, std::string(loaded.status().message())});
    }
    return refuse(absl::StrCat("does not load: ", loaded.status().message()));
  }
  std::lock_guard<std::mutex> lock(mu_);
  return older_[set_name].emplace(version, *std::move(loaded)).first->second;
}

std::vector<v1::ModelSetSummary> ModelRegistry::List() const {
  std::lock_guard<std::mutex> lock(mu_);
  std::vector<v1::ModelSetSummary> out;
  for (const auto& [name, set] : sets_) {
    out.push_back(set->summary);
    out.back().set_is_default(name == options_.default_name);
  }
  return out;
}

uint64_t ModelRegistry::reloads() const {
  std::lock_guard<std::mutex> lock(mu_);
  return reloads_;
}

uint64_t ModelRegistry::failed_reloads() const {
  std::lock_guard<std::mutex> lock(mu_);
  return failed_reloads_;
}

}  // namespace wentwrong::service
