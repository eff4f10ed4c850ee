// Training of the forest engine: OpenCV's random trees (cv::ml::RTrees) on
// every training step's features and label, flattened into a ForestModel.
#pragma once

#include "absl/status/statusor.h"
#include "engine/identify/forest/forest_model.h"
#include "engine/identify/forest/forest_params.h"
#include "engine/identify/registry.h"

namespace wentwrong::forest {

// Trains a forest on the steps of `data` (subsampled with an even stride
// past params.max_steps). Deterministic: OpenCV's forest draws its bootstrap
// samples and split candidates from its own fixed-seed generator, so
// options.seed and options.threads are not used. InvalidArgument for a bad
// parameter or data set, Internal when OpenCV fails.
[[nodiscard]] absl::StatusOr<ForestModel> FitForest(const TrainingSet& data,
                                                    const ForestParams& params);

// The registry's train function: FitForest, then the bundle (engine
// "forest", the classes, the trees, the hyper-parameters) and one progress
// point with the training steps' loss (1 - accuracy) and macro F.
[[nodiscard]] absl::StatusOr<TrainResult> TrainForest(
    const TrainingSet& data, const TrainOptions& options);

}  // namespace wentwrong::forest
