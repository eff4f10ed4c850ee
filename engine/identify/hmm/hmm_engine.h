// The HMM engine (registry name "hmm"), after Altan & Sariel: one two-state
// HMM (safe, anomaly) per anomaly class; the class is the model with the
// highest likelihood of the sequence and its Viterbi path labels the steps.
// See docs/engines.md, section HMM.
#pragma once

#include <memory>

#include "absl/status/statusor.h"
#include "engine/identify/engine.h"
#include "engine/identify/registry.h"
#include "wentwrong/v1/model.pb.h"

namespace wentwrong::hmm {

// The registry entry: name "hmm", its parameters' help, train and load.
EngineKind Kind();

// Builds the engine from a bundle with engine "hmm". InvalidArgument naming
// the parameter for a missing or inconsistent tensor, or when a schema is
// present with another feature count.
[[nodiscard]] absl::StatusOr<std::unique_ptr<Engine>> LoadHmmEngine(
    const v1::ModelBundle& bundle);

}  // namespace wentwrong::hmm
