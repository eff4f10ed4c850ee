#include "engine/identify/forest/forest_params.h"

#include <cmath>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "engine/identify/param_keys.h"

namespace wentwrong::forest {
namespace {

// One integer key: its bounds, its field and its help line.
struct Key {
  const char* name;
  int min;
  int max;
  int ForestParams::*field;  // null for the boolean `balanced`
  const char* help;
};

const std::vector<Key>& Keys() {
  static const std::vector<Key>* keys = new std::vector<Key>{
      {"trees", 1, 10000, &ForestParams::trees, "trees in the forest"},
      {"max_depth", 1, 25, &ForestParams::max_depth, "deepest split"},
      {"min_samples", 1, 1000000, &ForestParams::min_samples,
       "a node with fewer training steps is a leaf"},
      {"active_vars", 0, 100000, &ForestParams::active_vars,
       "features tried at each split (0: sqrt of the features)"},
      {"max_steps", 100, 10000000, &ForestParams::max_steps,
       "most training steps used (more are subsampled evenly)"},
      {"balanced", 0, 1, nullptr,
       "1: classes weighted by their inverse share of the training steps"},
  };
  return *keys;
}

int Get(const ForestParams& p, const Key& k) {
  return k.field != nullptr ? p.*k.field : (p.balanced ? 1 : 0);
}

}  // namespace

absl::StatusOr<ForestParams> ParseForestParams(const ParamMap& params) {
  ForestParams out;
  for (const auto& [name, text] : params) {
    absl::StatusOr<const Key*> found = FindParamKey(Keys(), name, "forest");
    if (!found.ok()) return found.status();
    const Key* key = *found;
    int value = 0;
    if (!absl::SimpleAtoi(text, &value) || value < key->min ||
        value > key->max) {
      return absl::InvalidArgumentError(absl::StrCat(
          "forest parameter ", name, "=\"", text, "\" is not an integer in [",
          key->min, ", ", key->max, "]"));
    }
    if (key->field != nullptr) {
      out.*key->field = value;
    } else {
      out.balanced = value != 0;
    }
  }
  return out;
}

std::vector<std::string> ForestParamsHelp() {
  const ForestParams defaults;
  std::vector<std::string> lines;
  for (const Key& k : Keys()) {
    lines.push_back(
        absl::StrCat(k.name, " (", Get(defaults, k), "): ", k.help));
  }
  return lines;
}

void RecordForestParams(const ForestParams& params, v1::ModelBundle* bundle) {
  auto& h = *bundle->mutable_hyperparameters();
  for (const Key& k : Keys()) h[k.name] = Get(params, k);
}

}  // namespace wentwrong::forest
