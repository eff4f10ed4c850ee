#include "fuzz/fuzz_models.h"

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>

#include "absl/status/statusor.h"
#include "engine/model/loader.h"

namespace wentwrong::fuzz {

namespace {

[[noreturn]] void Die(const std::string& what, const absl::Status& status) {
  std::fprintf(stderr, "fuzz: %s: %s\n", what.c_str(),
               std::string(status.message()).c_str());
  std::abort();
}

std::shared_ptr<const service::ServingModelSet> Load() {
  const char* source = std::getenv("WENTWRONG_SOURCE_DIR");
  const std::filesystem::path root =
      std::filesystem::path(source != nullptr ? source
                                              : WENTWRONG_FUZZ_SOURCE_DIR) /
      "models";
  absl::StatusOr<model::LoadedModelSet> loaded =
      model::LoadModelSet(root, "default");
  if (!loaded.ok()) Die("load " + root.string(), loaded.status());
  absl::StatusOr<std::shared_ptr<const service::ServingModelSet>> models =
      service::ServingModelSet::Create(*std::move(loaded));
  if (!models.ok()) Die("serve " + root.string(), models.status());
  return *std::move(models);
}

}  // namespace

std::shared_ptr<const service::ServingModelSet> ShippedModels() {
  static const std::shared_ptr<const service::ServingModelSet> models = Load();
  return models;
}

}  // namespace wentwrong::fuzz
