#include "engine/train/params.h"

#include <algorithm>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "engine/core/status_macros.h"

namespace wentwrong::train {

std::vector<std::string> ParamKeys(const EngineKind& kind) {
  std::vector<std::string> keys;
  for (const std::string& line : kind.params_help) {
    const size_t end = line.find_first_of(" (:");
    const std::string key = line.substr(0, end);
    if (!key.empty()) keys.push_back(key);
  }
  return keys;
}

absl::StatusOr<std::map<std::string, ParamMap>> ResolveParams(
    const ParamMap& given, const std::vector<std::string>& engines) {
  std::map<std::string, ParamMap> out;
  std::map<std::string, std::vector<std::string>> keys;
  for (const std::string& e : engines) {
    WW_ASSIGN_OR_RETURN(const EngineKind* kind, FindEngineKind(e));
    out[e];
    keys[e] = ParamKeys(*kind);
  }
  for (const auto& [key, value] : given) {
    const size_t dot = key.find('.');
    if (dot != std::string::npos && FindEngineKind(key.substr(0, dot)).ok()) {
      const std::string engine = key.substr(0, dot);
      if (!out.contains(engine)) {
        return absl::InvalidArgumentError(
            absl::StrCat("--param ", key, ": engine ", engine,
                         " is not among the engines run (",
                         absl::StrJoin(engines, ", "), ")"));
      }
      out[engine][key.substr(dot + 1)] = value;
      continue;
    }
    std::vector<std::string> known;
    bool used = false;
    for (const std::string& e : engines) {
      const std::vector<std::string>& k = keys[e];
      if (std::find(k.begin(), k.end(), key) != k.end()) {
        out[e][key] = value;
        used = true;
      }
      for (const std::string& name : k) known.push_back(e + "." + name);
    }
    if (!used) {
      return absl::InvalidArgumentError(
          absl::StrCat("--param ", key, ": no engine run declares it; known: ",
                       known.empty() ? "none" : absl::StrJoin(known, ", ")));
    }
  }
  return out;
}

}  // namespace wentwrong::train
