// The steps of `wentwrong train` that `wentwrong promote` shares: one
// engine trained (with --tune or inner validation) into a version being
// written, the detector, the sound classifier.
#pragma once

#include <cstdint>
#include <map>
#include <string>

#include "absl/status/status.h"
#include "clients/cli/detector_flags.h"
#include "clients/cli/sound_training.h"
#include "engine/data/dataset.h"
#include "engine/detect/detector.h"
#include "engine/identify/registry.h"
#include "engine/model/model_set.h"
#include "wentwrong/v1/model.pb.h"

namespace wentwrong::cli {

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

// --epochs N goes to every engine of `p` that declares "epochs" unless
// --param sets it already; InvalidArgument when none declares it.
absl::Status ApplyEpochs(int64_t epochs, std::map<std::string, ParamMap>* p);

// Trains `engine` on every episode of `dataset` with `params` (tuned or
// weighted by inner validation as `f` says) into `writer`, with its
// training curve beside it, and prints one line; `trained` receives the
// bundle.
absl::Status TrainOne(const Dataset& dataset, const std::string& engine,
                      const TrainFlags& f, const ParamMap& params,
                      model::VersionWriter& writer, v1::ModelBundle* trained);

// Trains the detector on every episode and adds detector.pb.
absl::Status TrainDetectorInto(const Dataset& dataset, const TrainFlags& f,
                               model::VersionWriter& writer);

// The detector's options from `f` (seed and the --detector-* flags).
detect::DetectorTrainOptions DetectorOptions(const TrainFlags& f);

// Trains the sound classifier and adds sound.pb with the schema and
// classes of `engine_bundle` (the set's).
absl::Status TrainSoundInto(const TrainFlags& f,
                            const v1::ModelBundle& engine_bundle,
                            model::VersionWriter& writer);

}  // namespace wentwrong::cli
