// Engine hyper-parameters from the command line: `--param key=value` for
// every engine that declares the key, `--param engine.key=value` for one.
#pragma once

#include <map>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "engine/identify/registry.h"

namespace wentwrong::train {

// The keys an engine declares in its params_help lines ("key (default):
// meaning"), in order.
std::vector<std::string> ParamKeys(const EngineKind& kind);

// Splits `given` among `engines` (registry names). A key "E.k" whose prefix
// E is a registered engine goes to E as "k" (InvalidArgument if E is not one
// of `engines`); any other key goes to every engine of `engines` that
// declares it (InvalidArgument naming the key and the declared keys if none
// does). Values are passed on unchanged; each engine checks its own. The
// result has an entry for every engine, empty when nothing applies.
[[nodiscard]] absl::StatusOr<std::map<std::string, ParamMap>> ResolveParams(
    const ParamMap& given, const std::vector<std::string>& engines);

}  // namespace wentwrong::train
