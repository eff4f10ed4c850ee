// Registry entries of the two CRF engines: "crf-lbfgs" (batch L-BFGS on the
// regularised likelihood) and "crf-arow" (online AROW). Both share the model
// of crf_model.h, the attributes of crf_features.h and the bundle of
// crf_engine.h; their hyper-parameters (--param key=value) are listed in
// params_help with their defaults.
#pragma once

#include "engine/identify/registry.h"

namespace wentwrong::crf {

EngineKind LbfgsKind();
EngineKind ArowKind();

}  // namespace wentwrong::crf
