// The "lstm" engine: one LSTM layer, a linear layer and a softmax over the
// classes (Altan & Sariel's identifier), float32, with parameters in
// PyTorch's nn.LSTM / nn.Linear layout.
//
// Bundle contents: parameters "lstm.weight_ih_l0" [4H, I],
// "lstm.weight_hh_l0" [4H, H], "lstm.bias_ih_l0" [4H], "lstm.bias_hh_l0"
// [4H], "linear.weight" [C, H], "linear.bias" [C] (gate order i, f, g, o);
// hyperparameters "input", "hidden", "classes" and the training options.
#pragma once

#include <memory>

#include "absl/status/statusor.h"
#include "engine/identify/engine.h"
#include "engine/identify/lstm/lstm_params.h"
#include "engine/identify/registry.h"
#include "wentwrong/v1/model.pb.h"

namespace wentwrong::lstm {

// The registry entry: name "lstm", its params_help, TrainLstmBundle and
// LoadLstm.
EngineKind Kind();

// Trains on `data` with `options.params` (see LstmParamsHelp) and returns a
// bundle with engine, format, classes, parameters and hyperparameters set,
// loadable by LoadLstm as it is. InvalidArgument for a bad param or an
// inconsistent training set.
[[nodiscard]] absl::StatusOr<TrainResult> TrainLstmBundle(
    const TrainingSet& data, const TrainOptions& options);

// Builds the engine from `bundle`. InvalidArgument naming the parameter or
// field when the engine is not "lstm", a parameter is missing, has the wrong
// shape for the recorded input size, hidden size or class count, or holds a
// non-finite value, or the schema's feature count disagrees with "input".
[[nodiscard]] absl::StatusOr<std::unique_ptr<Engine>> LoadLstm(
    const v1::ModelBundle& bundle);

// Writes `params` into bundle->parameters and the shape into
// bundle->hyperparameters ("input", "hidden", "classes").
void StoreParams(const LstmParams<float>& params, v1::ModelBundle* bundle);

// Reads parameters written by StoreParams, validating every shape.
[[nodiscard]] absl::StatusOr<LstmParams<float>> ReadParams(
    const v1::ModelBundle& bundle);

}  // namespace wentwrong::lstm
