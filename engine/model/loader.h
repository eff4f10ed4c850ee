// Loading a model set into engines ready to serve.
#pragma once

#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "engine/identify/engine.h"
#include "engine/model/model_set.h"
#include "wentwrong/v1/model.pb.h"

namespace wentwrong::model {

// The ModelBundle.engine of a model set's anomaly detector (detector.pb,
// engine/detect). It is not an identification engine: LoadEngines keeps its
// bundle aside for the detector code to build.
inline constexpr char kDetectorBundleEngine[] = "detector";
// The ModelBundle.engine of a model set's sound classifier (sound.pb,
// engine/fusion; = fusion::kSoundBundleEngine). Kept aside like the
// detector's for the raw fusion to build.
inline constexpr char kSoundBundleEngine[] = "sound";

// The engines of one complete version. Immutable; engines are shared so
// that sessions may keep them alive across a reload.
struct LoadedModelSet {
  std::string name;
  std::string version;
  std::filesystem::path dir;
  std::vector<std::string> classes;  // shared by every engine; 0 is safe
  v1::FeatureSchema schema;          // shared by every engine
  std::vector<v1::ModelBundle> bundles;
  // The identification engines, in bundle order (the detector and the
  // sound classifier left out).
  std::vector<std::shared_ptr<const Engine>> engines;
  // The detector's bundle, when the version has one.
  std::optional<v1::ModelBundle> detector_bundle;
  // The sound classifier's bundle, when the version has one.
  std::optional<v1::ModelBundle> sound_bundle;

  // The engine named `engine`, or nullptr.
  std::shared_ptr<const Engine> Find(const std::string& engine) const;
};

// Builds the engines of `set` with LoadEngine (engine/identify/registry.h)
// and sets the detector and sound bundles aside (unchecked: their own
// code validates them). Errors name the bundle file; an engine this build
// does not know is NotFound; a set without an identification engine
// (say a detector or sound classifier only) is InvalidArgument.
[[nodiscard]] absl::StatusOr<LoadedModelSet> LoadEngines(
    const ModelSetVersion& set);

// The newest complete version of root/name (FindNewestComplete), loaded.
// A version whose bundles do not load into engines is skipped like an
// incomplete one. NotFound if none loads.
[[nodiscard]] absl::StatusOr<LoadedModelSet> LoadModelSet(
    const std::filesystem::path& root, const std::string& name,
    const ModelSetReadOptions& options = {},
    std::vector<std::pair<std::string, std::string>>* skipped = nullptr);

}  // namespace wentwrong::model
