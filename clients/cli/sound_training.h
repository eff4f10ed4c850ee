// `wentwrong train --sound`: the sound classifier (engine/fusion/sound.h)
// trained on labelled windows of synthesised audio scenes
// (sim/sound_scenes.h), scored on held-out scenes, as a sound.pb bundle.
#pragma once

#include <cstdint>
#include <string>

#include "absl/status/statusor.h"
#include "common/flags.h"
#include "wentwrong/v1/model.pb.h"

namespace wentwrong::cli {

struct SoundFlags {
  bool enabled = false;
  int64_t scenes = 200;  // 4 s each, cycling through the four kinds
  double holdout = 0.2;  // share of the scenes held out for scoring
  int64_t folds = 5;     // trainAuto's cross-validation folds

  // Registers --sound, --sound-scenes, --sound-holdout and --sound-folds.
  void Add(FlagSet& flags);
  // InvalidArgument naming the flag: scenes in [4, 100000], holdout in
  // (0, 1), folds in [2, 20].
  [[nodiscard]] absl::Status Validate() const;
};

// Trains on the scenes drawn with `seed` that are not held out, scores the
// held-out ones and returns the bundle (engine "sound", provenance with
// "holdout_accuracy", window and example counts) with `schema_from`'s
// schema and classes, so that it joins that bundle's model set version.
// Prints the confusion matrix and accuracy to stdout.
[[nodiscard]] absl::StatusOr<v1::ModelBundle> TrainSoundBundle(
    const SoundFlags& flags, uint64_t seed, const v1::ModelBundle& schema_from);

}  // namespace wentwrong::cli
