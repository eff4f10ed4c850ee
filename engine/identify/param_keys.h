// The lookup of an engine's --param name among the keys it knows, shared by
// the engines' parameter parsers.
#pragma once

#include <string>
#include <vector>
#include "absl/strings/string_view.h"

#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"

namespace wentwrong {

// The key of `keys` (each with a `const char* name`) named `name`, or
// INVALID_ARGUMENT naming `engine`'s unknown parameter and the known ones.
template <typename Key>
absl::StatusOr<const Key*> FindParamKey(const std::vector<Key>& keys,
                                        absl::string_view name,
                                        absl::string_view engine) {
  for (const Key& k : keys) {
    if (name == k.name) return &k;
  }
  std::vector<std::string> names;
  for (const Key& k : keys) names.push_back(k.name);
  return absl::InvalidArgumentError(
      absl::StrCat("unknown ", engine, " parameter \"", name,
                   "\"; known: ", absl::StrJoin(names, ", ")));
}

}  // namespace wentwrong
