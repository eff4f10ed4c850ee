// The shipped model set models/default (remade by `make models`) loads as
// wentwrongd loads it, with every engine and the detector.
#include <cstdlib>
#include <filesystem>

#include "engine/identify/registry.h"
#include "engine/model/loader.h"
#include "gtest/gtest.h"
#include "service/serving_models.h"

namespace wentwrong {
namespace {

TEST(ShippedModelsTest, DefaultHasEveryEngineAndTheDetector) {
  const char* root = std::getenv("WENTWRONG_SOURCE_DIR");
  ASSERT_NE(root, nullptr);
  absl::StatusOr<model::LoadedModelSet> set =
      model::LoadModelSet(std::filesystem::path(root) / "models", "default");
  ASSERT_TRUE(set.ok()) << set.status();
  for (const EngineKind& kind : EngineKinds()) {
    EXPECT_NE(set->Find(kind.name), nullptr) << kind.name;
  }
  EXPECT_EQ(set->classes.front(), "SAFE");
  ASSERT_TRUE(set->detector_bundle.has_value());
  absl::StatusOr<std::shared_ptr<const service::ServingModelSet>> serving =
      service::ServingModelSet::Create(*std::move(set));
  ASSERT_TRUE(serving.ok()) << serving.status();
  EXPECT_NE((*serving)->detector, nullptr);
  EXPECT_NE((*serving)->encoder, nullptr);
}

TEST(ShippedModelsTest, OnlyOneVersionIsShipped) {
  const char* root = std::getenv("WENTWRONG_SOURCE_DIR");
  ASSERT_NE(root, nullptr);
  int versions = 0;
  for (const auto& entry : std::filesystem::directory_iterator(
           std::filesystem::path(root) / "models" / "default")) {
    versions += entry.is_directory();
  }
  EXPECT_EQ(versions, 1);
}

}  // namespace
}  // namespace wentwrong
