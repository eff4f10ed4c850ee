// The forest engine: a random forest labels every step from its features
// alone (the encoder's window statistics carry the history); registry name
// "forest" (docs/engines.md, "Forest").
#pragma once

#include <memory>

#include "absl/status/statusor.h"
#include "engine/identify/engine.h"
#include "engine/identify/registry.h"
#include "wentwrong/v1/model.pb.h"

namespace wentwrong::forest {

// Loads a "forest" bundle; InvalidArgument naming the parameter for a
// damaged one (see CheckForest) or one whose schema width differs.
[[nodiscard]] absl::StatusOr<std::unique_ptr<Engine>> LoadForestEngine(
    const v1::ModelBundle& bundle);

// The registry entry.
EngineKind Kind();

}  // namespace wentwrong::forest
