// The model sets a server serves: loaded once per version, immutable, and
// shared by every session that started on them. A reload swaps in a new
// version for new sessions; running sessions keep theirs alive.
#pragma once

#include <filesystem>
#include <map>
#include <memory>
#include <mutex>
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
  // on. 0: only the served version.
  uint32_t resume_versions = 2;
  model::ModelSetReadOptions read;
};

// Thread-safe: Find and List may run while Reload runs.
class ModelRegistry {
 public:
  explicit ModelRegistry(ModelRegistryOptions options);

  // Loads the newest complete version of every model set under root. A set
  // whose newest version fails to load keeps the version it served (or is
  // left out, if it has none), and the failure is returned (the other sets
  // still reload). FailedPrecondition when the default set is not loaded
  // afterwards.
  [[nodiscard]] absl::Status Reload();

  // The set named `name` (empty: the default). NotFound listing the names
  // served when there is none.
  [[nodiscard]] absl::StatusOr<std::shared_ptr<const ServingModelSet>> Find(
      const std::string& name) const;

  // The set named `name` (empty: the default) at exactly `version`, for a
  // resumed stream: the served version, or one of the
  // options().resume_versions versions before it in the model folder
  // (loaded on first use, outside the registry's lock, then kept).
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
  uint64_t reloads_ ABSL_GUARDED_BY(mu_) = 0;
  uint64_t failed_reloads_ ABSL_GUARDED_BY(mu_) = 0;
};

}  // namespace wentwrong::service
