#include "engine/identify/registry.h"

#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "engine/identify/crf/crf_kinds.h"
#include "engine/identify/forest/forest_engine.h"
#include "engine/identify/hmm/hmm_engine.h"
#include "engine/identify/lstm/lstm_engine.h"

namespace wentwrong {

const std::vector<EngineKind>& EngineKinds() {
  static const std::vector<EngineKind>* kinds = new std::vector<EngineKind>{
      lstm::Kind(),    hmm::Kind(),    crf::LbfgsKind(),
      crf::ArowKind(), forest::Kind(),
  };
  return *kinds;
}

absl::StatusOr<const EngineKind*> FindEngineKind(std::string_view name) {
  std::vector<std::string> names;
  for (const EngineKind& kind : EngineKinds()) {
    if (kind.name == name) return &kind;
    names.push_back(kind.name);
  }
  return absl::NotFoundError(
      absl::StrCat("unknown engine \"", std::string(name),
                   "\"; known: ", absl::StrJoin(names, ", ")));
}

absl::StatusOr<std::unique_ptr<Engine>> LoadEngine(
    const v1::ModelBundle& bundle) {
  absl::StatusOr<const EngineKind*> kind = FindEngineKind(bundle.engine());
  if (!kind.ok()) return kind.status();
  return (*kind)->load(bundle);
}

absl::StatusOr<std::vector<std::string>> ParseEngineList(
    std::string_view list) {
  std::vector<std::string> names;
  // Debian's Abseil has its own string_view, distinct from std::string_view.
  const std::vector<std::string> parts =
      absl::StrSplit(std::string(list), ',', absl::SkipEmpty());
  for (const std::string& part : parts) {
    if (part == "all") {
      for (const EngineKind& kind : EngineKinds()) names.push_back(kind.name);
      continue;
    }
    absl::StatusOr<const EngineKind*> kind = FindEngineKind(part);
    if (!kind.ok()) return kind.status();
    names.push_back((*kind)->name);
  }
  if (names.empty()) return absl::InvalidArgumentError("no engine named");
  return names;
}

}  // namespace wentwrong
