// The model sets a server serves: loaded once per version, immutable, and
// shared by every session that started on them. A reload swaps in a new
// version for new sessions; running sessions keep theirs alive.
#pragma once

#include <filesystem>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "engine/detect/detector.h"
#include "engine/features/encoder.h"
#include "engine/fusion/sound.h"
#include "engine/model/loader.h"
#include "wentwrong/v1/service.pb.h"

namespace wentwrong::service {

// One loaded version with everything a session needs. Immutable.
struct ServingModelSet {
  model::LoadedModelSet set;  // engines, classes, schema
  std::unique_ptr<const FeatureEncoder> encoder;
  // The detector of SAFE behaviour; null when the set has none.
  std::shared_ptr<const detect::NominalDetector> detector;
  // The sound classifier raw audio is fused with (sound.pb); null when the
  // set has none (raw sessions then hear NO_SOUND at every tick).
  std::shared_ptr<const fusion::SoundClassifier> sound;
  v1::ModelSetSummary summary;  // is_default is filled by the registry
  // Each engine's consensus weight (engine/identify/consensus.h), by name:
  // its bundle's provenance.metrics["consensus_weight"] (set by wentwrong
  // train --tune or --inner-folds), 1 when the bundle has none.
  std::map<std::string, double> consensus_weights;

  // Builds the encoder, the detector (from set.detector_bundle) and the
  // sound classifier (from set.sound_bundle) of `set`. InvalidArgument
  // naming the bundle when they do not build.
  [[nodiscard]] static absl::StatusOr<std::shared_ptr<const ServingModelSet>>
  Create(model::LoadedModelSet set);
};

struct ModelRegistryOptions {
  // Folder holding <name>/<version>/ model sets (flag --models).
  std::filesystem::path root = "models";
  // The set a Start without model_set gets (flag --model-set).
  std::string default_name = "default";
  // How many versions older than the served one a resumed stream
  // (StartOptions.resume) may ask for, per model set (flag
  // --resume-versions): the newest this many versions before the served
  // one in the model folder. Each is loaded on its first resume and kept
  // while it stays among them, so a stream that began before a reload (or
  // on a replica that reloaded earlier) resumes on the version it began
  // on. Only versions that load count: an incomplete version (no
  // MANIFEST) or a damaged one is passed over. 0: only the served version.
  uint32_t resume_versions = 2;
  model::ModelSetReadOptions read;
};

// What a reload did with one version of a model set, reported once per
// version (a damaged version is not tried again until its MANIFEST
// changes).
struct VersionOutcome {
  std::string set;
  std::string version;
  bool loaded = false;  // swapped in; else damaged (`reason` says why)
  std::string reason;
};

// Thread-safe: Find and List may run while Reload runs.
class ModelRegistry {
 public:
  explicit ModelRegistry(ModelRegistryOptions options);

  // Loads the newest version that loads of every model set under root,
  // newer than the one served: damaged versions above it are passed over
  // (each reported once in `outcomes`, if given, and remembered), and
  // incomplete ones (no MANIFEST: still being written) silently. A set
  // keeps the version it served when nothing newer loads. The result is an
  // error only when something new went wrong: UNAVAILABLE when a set's
  // newest version is newly found damaged and no version newer than the
  // one served loaded, or a set cannot be listed or has no version that
  // loads;
  // FailedPrecondition when the default set is not loaded afterwards. A
  // damaged version already reported, or one below the version swapped in,
  // fails no reload.
  [[nodiscard]] absl::Status Reload(
      std::vector<VersionOutcome>* outcomes = nullptr);

  // The set named `name` (empty: the default). NotFound listing the names
  // served when there is none.
  [[nodiscard]] absl::StatusOr<std::shared_ptr<const ServingModelSet>> Find(
      const std::string& name) const;

  // The set named `name` (empty: the default) at exactly `version`, for a
  // resumed stream: the served version, or one of the
  // options().resume_versions versions that load before it in the model
  // folder (loaded on first use, outside the registry's lock, then kept;
  // incomplete and damaged versions do not count).
  // FailedPrecondition naming the version wanted and the one served when it
  // is neither (or does not load: with the reason); NotFound as Find.
  [[nodiscard]] absl::StatusOr<std::shared_ptr<const ServingModelSet>>
  FindVersion(const std::string& name, const std::string& version) const;

  // Every set served, by name.
  std::vector<v1::ModelSetSummary> List() const;

  // How many reloads swapped in a new version; how many failed.
  uint64_t reloads() const;
  uint64_t failed_reloads() const;
  const ModelRegistryOptions& options() const { return options_; }

 private:
  const ModelRegistryOptions options_;
  mutable std::mutex mu_;
  std::map<std::string, std::shared_ptr<const ServingModelSet>> sets_
      ABSL_GUARDED_BY(mu_);
  // Older versions loaded for resumed streams, by set name, then version;
  // pruned to those still among the resume_versions before the served one.
  mutable std::map<
      std::string,
      std::map<std::string, std::shared_ptr<const ServingModelSet>>>
      older_ ABSL_GUARDED_BY(mu_);
  // Damaged versions found by Reload or FindVersion, by set name, then
  // version: the reason and the MANIFEST's time then (a version is tried
  // again when it changes). Intact versions FindVersion checked are kept
  // with an empty reason.
  struct Verdict {
    std::filesystem::file_time_type manifest_time;
    std::string reason;  // empty: intact
  };
  // The MANIFEST time of root/set/version; nullopt when it has none.
  std::optional<std::filesystem::file_time_type> ManifestTime(
      const std::string& set, const std::string& version) const;
  // The verdict kept on set/version if its MANIFEST is still at `time`.
  std::optional<Verdict> Cached(const std::string& set,
                                const std::string& version,
                                std::filesystem::file_time_type time) const;
  void Remember(const std::string& set, const std::string& version,
                Verdict verdict) const;
  // Whether root/set/version loads or could (kept for resumes, or complete
  // and intact as read); else `damage` says why not.
  bool Loadable(const std::string& set, const std::string& version,
                std::string* damage) const;
  // The newest version of `set` newer than `served` (empty: none yet) that
  // loads; null when none does. Every version loaded or newly found
  // damaged joins `outcomes`; `newest_failed` is set when the newest
  // complete version is newly found damaged and nothing loaded.
  std::shared_ptr<const ServingModelSet> LoadNewer(
      const std::string& set, const std::string& served,
      std::vector<VersionOutcome>* outcomes, bool* newest_failed,
      std::vector<std::string>* failures) const;
  mutable std::map<std::string, std::map<std::string, Verdict>> verdicts_
      ABSL_GUARDED_BY(mu_);
  uint64_t reloads_ ABSL_GUARDED_BY(mu_) = 0;
  uint64_t failed_reloads_ ABSL_GUARDED_BY(mu_) = 0;
};

}  // namespace wentwrong::service
