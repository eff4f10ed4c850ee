#include "clients/cli/sound_training.h"

#include <chrono>
#include <cstdio>
#include <vector>

#include "absl/strings/str_cat.h"
#include "engine/fusion/sound.h"
#include "engine/model/clock.h"
#include "engine/train/train.h"
#include "sim/sound_scenes.h"

namespace wentwrong::cli {

void SoundFlags::Add(FlagSet& flags) {
  flags.AddBool("sound", &enabled,
                "also train the sound classifier (sound.pb) on synthesised "
                "audio scenes drawn with --seed");
  flags.AddInt("sound-scenes", &scenes,
               "synthesised 4 s audio scenes for the sound classifier");
  flags.AddDouble("sound-holdout", &holdout,
                  "share of the sound scenes held out for its accuracy");
  flags.AddInt("sound-folds", &folds,
               "cross-validation folds choosing the sound SVM's C and gamma");
}

absl::Status SoundFlags::Validate() const {
  if (scenes < 4 || scenes > 100000) {
    return absl::InvalidArgumentError(
        absl::StrCat("--sound-scenes: ", scenes, " is not in [4, 100000]"));
  }
  if (!(holdout > 0.0 && holdout < 1.0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("--sound-holdout: ", holdout, " is not in (0, 1)"));
  }
  if (folds < 2 || folds > 20) {
    return absl::InvalidArgumentError(
        absl::StrCat("--sound-folds: ", folds, " is not in [2, 20]"));
  }
  return absl::OkStatus();
}

absl::StatusOr<v1::ModelBundle> TrainSoundBundle(
    const SoundFlags& flags, uint64_t seed,
    const v1::ModelBundle& schema_from) {
  if (absl::Status valid = flags.Validate(); !valid.ok()) return valid;
  const auto start = std::chrono::steady_clock::now();
  sim::SoundSceneOptions scenes;
  scenes.scenes = static_cast<int>(flags.scenes);
  const fusion::SoundOptions options;
  const std::vector<sim::SoundWindow> windows =
      sim::MakeSoundWindows(scenes, options, seed);
  const std::vector<fusion::SoundExample> train =
      sim::SoundExamples(windows, flags.holdout, false);
  fusion::SoundTrainOptions train_options;
  train_options.folds = static_cast<int>(flags.folds);
  train_options.seed = seed;
  absl::StatusOr<std::unique_ptr<fusion::SoundClassifier>> classifier =
      fusion::SoundClassifier::Train(train, options, train_options);
  if (!classifier.ok()) {
    return absl::Status(classifier.status().code(),
                        absl::StrCat("sound: ", classifier.status().message()));
  }
  const sim::SoundConfusion confusion =
      sim::EvaluateSound(**classifier, windows, flags.holdout);
  int held_out_windows = 0, train_scenes = 0;
  for (const auto& row : confusion.counts) {
    for (const int n : row) held_out_windows += n;
  }
  for (int s = 0; s < scenes.scenes; ++s) {
    if (!sim::HeldOut(s, flags.holdout)) ++train_scenes;
  }
  (*classifier)->set_metric("holdout_accuracy", confusion.accuracy());
  (*classifier)->set_metric("holdout_windows", held_out_windows);
  (*classifier)
      ->set_metric("train_fragments", static_cast<double>(train.size()));

  v1::ModelBundle bundle = (*classifier)->ToBundle();
  *bundle.mutable_classes() = schema_from.classes();
  *bundle.mutable_schema() = schema_from.schema();
  v1::Provenance* p = bundle.mutable_provenance();
  p->set_data_name(absl::StrCat("synthesised audio scenes, seed ", seed));
  p->set_train_episodes(static_cast<uint32_t>(train_scenes));
  p->set_seed(seed);
  p->set_train_seconds(
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
          .count());
  p->set_created_at(model::FormatRfc3339(std::chrono::system_clock::now()));
  p->set_tool_version(train::ToolVersion());

  std::printf(
      "sound: %d scenes (%d for training, %zu fragments), %d held-out "
      "windows\n%saccuracy on held-out quiet, ego noise and drop windows: "
      "%.3f\n",
      scenes.scenes, train_scenes, train.size(), held_out_windows,
      confusion.Format().c_str(), confusion.accuracy());
  return bundle;
}

}  // namespace wentwrong::cli
