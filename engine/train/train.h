// The train pipeline: data set episodes in, a complete model bundle out.
// Fits the feature schema on the training episodes, encodes them, trains the
// engine through the registry and fills in classes, schema and provenance.
#pragma once

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "engine/core/types.h"
#include "engine/data/dataset.h"
#include "engine/identify/registry.h"
#include "wentwrong/v1/model.pb.h"

namespace wentwrong::train {

// Trains `engine` (a registry name) on dataset.episodes[i] for every i in
// `train_episodes` (distinct, in range, at least one). On success the
// bundle is complete and loadable: format, engine, classes (the data set's,
// safe first), the schema fitted on the training episodes, the engine's
// parameters and hyper-parameters, and provenance (data name, data hash,
// training episode count, seed, epochs, train seconds, created_at, tool
// version, and the final training loss and F-score as metrics
// "train_loss"/"train_f1"). NotFound for an unknown engine; InvalidArgument
// naming the episode and step for bad indices or labels, or the engine's own
// error for a bad parameter.
[[nodiscard]] absl::StatusOr<TrainResult> TrainEngine(
    const Dataset& dataset, const std::vector<int>& train_episodes,
    const std::string& engine, const TrainOptions& options);

// Encodes dataset.episodes[i] for every i in `episodes` with the schema of
// `bundle`, labels mapped to the bundle's classes. InvalidArgument naming
// the episode (and step) for a bad index, an observation that does not
// encode or a label the bundle does not know.
[[nodiscard]] absl::StatusOr<std::vector<LabelledSequence>> EncodeEpisodes(
    const v1::ModelBundle& bundle, const Dataset& dataset,
    const std::vector<int>& episodes);

// The hash recorded as provenance.data_hash: "fnv1a64:" and 16 hex digits of
// FNV-1a over the deterministic protobuf serialisation of the data set's
// info and of every listed episode (manifest line and steps), in order.
std::string HashEpisodes(const Dataset& dataset,
                         const std::vector<int>& episodes);

// This build's version, as recorded in provenance.tool_version.
std::string ToolVersion();

}  // namespace wentwrong::train
