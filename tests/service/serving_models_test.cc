// ServingModelSet and ModelRegistry: building, finding and reloading the
// served model sets.
#include "service/serving_models.h"

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <string>

#include "engine/model/model_set.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/service/test_models.h"

namespace wentwrong::service {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;
using wentwrong::testing::TestModelRoot;
using wentwrong::testing::TestModels;

TEST(ServingModelSetTest, RefusesASchemaThatDoesNotBuild) {
  model::LoadedModelSet set = TestModels()->set;
  set.schema.set_encoder("nope/v1");
  absl::StatusOr<std::shared_ptr<const ServingModelSet>> s =
      ServingModelSet::Create(set);
  EXPECT_EQ(s.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.status().message(), HasSubstr("lstm.pb"));
}

TEST(ServingModelSetTest, RefusesADetectorThatDoesNotLoad) {
  model::LoadedModelSet set = TestModels()->set;
  ASSERT_TRUE(set.detector_bundle.has_value());
  set.detector_bundle->mutable_parameters()->clear();
  absl::StatusOr<std::shared_ptr<const ServingModelSet>> s =
      ServingModelSet::Create(set);
  EXPECT_EQ(s.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.status().message(), HasSubstr("detector.pb"));
}

// A small trained sound classifier's bundle: two well separated classes.
v1::ModelBundle SoundBundle() {
  std::vector<fusion::SoundExample> examples;
  const fusion::SoundOptions options;
  const size_t width = 2 * options.coefficients + 1;
  for (int i = 0; i < 40; ++i) {
    fusion::SoundExample& e = examples.emplace_back();
    const bool drop = i % 2 == 0;
    e.label = drop ? v1::SOUND_CLASS_DROP : v1::SOUND_CLASS_EGO_NOISE;
    for (size_t k = 0; k < width; ++k) {
      e.features.push_back((drop ? 1.0f : -1.0f) + 0.01f * (i % 7) +
                           0.001f * k);
    }
  }
  absl::StatusOr<std::unique_ptr<fusion::SoundClassifier>> trained =
      fusion::SoundClassifier::Train(examples, options, {});
  EXPECT_TRUE(trained.ok()) << trained.status();
  return trained.ok() ? (*trained)->ToBundle() : v1::ModelBundle();
}

TEST(ServingModelSetTest, BuildsTheSoundClassifierAndRefusesADamagedOne) {
  model::LoadedModelSet set = TestModels()->set;
  set.sound_bundle = SoundBundle();
  absl::StatusOr<std::shared_ptr<const ServingModelSet>> s =
      ServingModelSet::Create(set);
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_NE((*s)->sound, nullptr);
  // The sound classifier is not an engine of the summary.
  for (const v1::EngineSummary& e : (*s)->summary.engines()) {
    EXPECT_NE(e.engine(), "sound");
  }
  set.sound_bundle->mutable_parameters()->clear();
  s = ServingModelSet::Create(set);
  EXPECT_EQ(s.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.status().message(), HasSubstr("sound.pb"));
}

TEST(ServingModelSetTest, SummaryDescribesTheSet) {
  const v1::ModelSetSummary& s = TestModels()->summary;
  EXPECT_EQ(s.name(), "default");
  EXPECT_EQ(s.version(), TestModels()->set.version);
  EXPECT_EQ(s.classes_size(), 4);
  ASSERT_EQ(s.engines_size(), 4);
  EXPECT_EQ(s.engines(0).engine(), "lstm");
  EXPECT_GT(s.engines(0).train_episodes(), 0u);
  EXPECT_THAT(s.engines(0).data_hash(), HasSubstr("fnv1a64:"));
  EXPECT_TRUE(s.nominal_detector());
  EXPECT_NE(TestModels()->detector, nullptr);
  EXPECT_FALSE(s.loaded_at().empty());
}

class ModelRegistryTest : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = fs::temp_directory_path() /
            ("ww_registry_test_" + std::to_string(::getpid()) + "_" +
             ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(root_);
    fs::create_directories(root_);
    fs::copy(TestModelRoot() / "default", root_ / "default",
             fs::copy_options::recursive);
    fs::copy(TestModelRoot() / "default", root_ / "other",
             fs::copy_options::recursive);
  }
  void TearDown() override { fs::remove_all(root_); }

  // A newer version of `name` holding the test set's bundles.
  std::string WriteVersion(const std::string& name) {
    absl::StatusOr<model::VersionWriter> w =
        model::VersionWriter::Begin(root_, name);
    EXPECT_TRUE(w.ok()) << w.status();
    for (const v1::ModelBundle& b : TestModels()->set.bundles) {
      EXPECT_TRUE(w->Add(b).ok());
    }
    EXPECT_TRUE(w->Commit().ok());
    return w->version();
  }

  ModelRegistry Registry(uint32_t resume_versions = 2) {
    ModelRegistryOptions options;
    options.root = root_;
    options.resume_versions = resume_versions;
    return ModelRegistry(options);
  }

  fs::path root_;
};

TEST_F(ModelRegistryTest, FindsAndListsTheSetsServed) {
  ModelRegistry registry = Registry();
  EXPECT_EQ(registry.Find("").status().code(), absl::StatusCode::kNotFound);
  ASSERT_TRUE(registry.Reload().ok());
  EXPECT_EQ(registry.reloads(), 1u);
  absl::StatusOr<std::shared_ptr<const ServingModelSet>> d = registry.Find("");
  ASSERT_TRUE(d.ok());
  EXPECT_EQ((*d)->set.name, "default");
  ASSERT_TRUE(registry.Find("other").ok());
  const absl::Status missing = registry.Find("nope").status();
  EXPECT_EQ(missing.code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(missing.message(), HasSubstr("default, other"));
  const std::vector<v1::ModelSetSummary> list = registry.List();
  ASSERT_EQ(list.size(), 2u);
  EXPECT_EQ(list[0].name(), "default");
  EXPECT_TRUE(list[0].is_default());
  EXPECT_FALSE(list[1].is_default());
}

TEST_F(ModelRegistryTest, ReloadSwapsInANewVersionAndKeepsTheOldAlive) {
  ModelRegistry registry = Registry();
  ASSERT_TRUE(registry.Reload().ok());
  const std::shared_ptr<const ServingModelSet> old = *registry.Find("");
  // Nothing new: nothing swapped.
  ASSERT_TRUE(registry.Reload().ok());
  EXPECT_EQ(registry.reloads(), 1u);
  EXPECT_EQ(*registry.Find(""), old);
  const std::string v = WriteVersion("default");
  ASSERT_TRUE(registry.Reload().ok());
  EXPECT_EQ(registry.reloads(), 2u);
  EXPECT_EQ((*registry.Find(""))->set.version, v);
  // A session holding the old version still has it.
  EXPECT_EQ(old->set.engines.size(), 4u);
}

TEST_F(ModelRegistryTest, ABrokenNewVersionKeepsTheOneServed) {
  ModelRegistry registry = Registry();
  ASSERT_TRUE(registry.Reload().ok());
  const std::string served = (*registry.Find("other"))->set.version;
  const std::string v = WriteVersion("other");
  // Damage the new version's LSTM bundle.
  {
    std::ofstream f(root_ / "other" / v / "lstm.pb",
                    std::ios::binary | std::ios::trunc);
    f << "broken";
  }
  const absl::Status s = registry.Reload();
  EXPECT_FALSE(s.ok());
  EXPECT_THAT(s.message(), HasSubstr("other"));
  EXPECT_EQ(registry.failed_reloads(), 1u);
  EXPECT_EQ((*registry.Find("other"))->set.version, served);
  EXPECT_TRUE(registry.Find("").ok());
}

TEST_F(ModelRegistryTest, FindVersionGivesAResumeTheVersionItBeganOn) {
  ModelRegistry registry = Registry();
  ASSERT_TRUE(registry.Reload().ok());
  const std::string v0 = (*registry.Find(""))->set.version;
  const std::string v1 = WriteVersion("default");
  ASSERT_TRUE(registry.Reload().ok());
  ASSERT_EQ((*registry.Find(""))->set.version, v1);
  // The served version is the served set itself.
  EXPECT_EQ(*registry.FindVersion("", v1), *registry.Find(""));
  // The one before it is loaded from the folder once, then kept.
  absl::StatusOr<std::shared_ptr<const ServingModelSet>> old =
      registry.FindVersion("", v0);
  ASSERT_TRUE(old.ok()) << old.status();
  EXPECT_EQ((*old)->set.version, v0);
  EXPECT_EQ((*old)->set.engines.size(), 4u);
  EXPECT_EQ(*registry.FindVersion("default", v0), *old);
  // A replica that started after the reload has it too.
  ModelRegistry later = Registry();
  ASSERT_TRUE(later.Reload().ok());
  absl::StatusOr<std::shared_ptr<const ServingModelSet>> there =
      later.FindVersion("", v0);
  ASSERT_TRUE(there.ok()) << there.status();
  EXPECT_EQ((*there)->set.version, v0);
  EXPECT_EQ(later.FindVersion("nope", v0).status().code(),
            absl::StatusCode::kNotFound);
}

TEST_F(ModelRegistryTest, FindVersionRefusesVersionsOutsideTheResumeWindow) {
  ModelRegistry registry = Registry(/*resume_versions=*/2);
  ASSERT_TRUE(registry.Reload().ok());
  const std::string v0 = (*registry.Find(""))->set.version;
  const std::string v1 = WriteVersion("default");
  const std::string v2 = WriteVersion("default");
  const std::string v3 = WriteVersion("default");
  ASSERT_TRUE(registry.Reload().ok());
  ASSERT_EQ((*registry.Find(""))->set.version, v3);
  EXPECT_TRUE(registry.FindVersion("", v2).ok());
  EXPECT_TRUE(registry.FindVersion("", v1).ok());
  for (const std::string& wanted :
       {v0, std::string("29991231T000000.000Z"), std::string("../other/") + v0,
        std::string("")}) {
    const absl::Status s = registry.FindVersion("", wanted).status();
    EXPECT_EQ(s.code(), absl::StatusCode::kFailedPrecondition) << wanted;
    EXPECT_THAT(s.message(), HasSubstr("cannot resume"));
    EXPECT_THAT(s.message(), HasSubstr(v3));
    EXPECT_THAT(s.message(), HasSubstr("--resume-versions"));
  }
  // None allowed: only the served version.
  ModelRegistry strict = Registry(/*resume_versions=*/0);
  ASSERT_TRUE(strict.Reload().ok());
  EXPECT_TRUE(strict.FindVersion("", v3).ok());
  EXPECT_EQ(strict.FindVersion("", v2).status().code(),
            absl::StatusCode::kFailedPrecondition);
}

TEST_F(ModelRegistryTest, FindVersionRefusesAnOlderVersionThatDoesNotLoad) {
  ModelRegistry registry = Registry();
  ASSERT_TRUE(registry.Reload().ok());
  const std::string v0 = (*registry.Find(""))->set.version;
  WriteVersion("default");
  ASSERT_TRUE(registry.Reload().ok());
  {
    std::ofstream f(root_ / "default" / v0 / "lstm.pb",
                    std::ios::binary | std::ios::trunc);
    f << "broken";
  }
  const absl::Status s = registry.FindVersion("", v0).status();
  EXPECT_EQ(s.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(s.message(), HasSubstr("does not load"));
  EXPECT_THAT(s.message(), HasSubstr("lstm"));
}

TEST_F(ModelRegistryTest, NoDefaultSetIsFailedPrecondition) {
  fs::remove_all(root_ / "default");
  ModelRegistry registry = Registry();
  const absl::Status s = registry.Reload();
  EXPECT_EQ(s.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(s.message(), HasSubstr("\"default\""));
  EXPECT_TRUE(registry.Find("other").ok());
}

// Damages version `v` of `name`: its LSTM bundle cut short.
void Truncate(const fs::path& root, const std::string& name,
              const std::string& v) {
  const fs::path bundle = root / name / v / "lstm.pb";
  fs::resize_file(bundle, fs::file_size(bundle) / 2);
}

TEST_F(ModelRegistryTest, BrokenVersionsDoNotUseUpTheResumeWindow) {
  ModelRegistry registry = Registry(/*resume_versions=*/2);
  ASSERT_TRUE(registry.Reload().ok());
  const std::string v1 = WriteVersion("default");
  ASSERT_TRUE(registry.Reload().ok());
  ASSERT_EQ((*registry.Find(""))->set.version, v1);
  // An episode began on v1. Then a truncated version, one without a
  // MANIFEST, and a good one came.
  const std::string truncated = WriteVersion("default");
  Truncate(root_, "default", truncated);
  const std::string incomplete = WriteVersion("default");
  fs::remove(root_ / "default" / incomplete / model::kManifestFile);
  const std::string v4 = WriteVersion("default");
  std::vector<VersionOutcome> outcomes;
  ASSERT_TRUE(registry.Reload(&outcomes).ok());
  ASSERT_EQ((*registry.Find(""))->set.version, v4);
  ASSERT_EQ(outcomes.size(), 1u);
  EXPECT_TRUE(outcomes[0].loaded);
  EXPECT_EQ(outcomes[0].version, v4);
  // The two versions before v4 that load are v1 and the first one.
  absl::StatusOr<std::shared_ptr<const ServingModelSet>> resumed =
      registry.FindVersion("", v1);
  ASSERT_TRUE(resumed.ok()) << resumed.status();
  EXPECT_EQ((*resumed)->set.version, v1);
  // Asked for, the damaged one says why.
  const absl::Status damaged = registry.FindVersion("", truncated).status();
  EXPECT_EQ(damaged.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(damaged.message(), HasSubstr("does not load"));
}

TEST_F(ModelRegistryTest, ADamagedVersionAboveTheRestFailsOneReloadOnly) {
  ModelRegistry registry = Registry();
  ASSERT_TRUE(registry.Reload().ok());
  const std::string served = (*registry.Find(""))->set.version;
  // A folder named by hand sorts above every written version.
  const std::string v0 = served;
  fs::copy(root_ / "default" / v0, root_ / "default" / "v9-by-hand",
           fs::copy_options::recursive);
  Truncate(root_, "default", "v9-by-hand");
  std::vector<VersionOutcome> outcomes;
  const absl::Status first = registry.Reload(&outcomes);
  EXPECT_EQ(first.code(), absl::StatusCode::kUnavailable);
  EXPECT_THAT(first.message(), HasSubstr("v9-by-hand"));
  ASSERT_EQ(outcomes.size(), 1u);
  EXPECT_FALSE(outcomes[0].loaded);
  EXPECT_EQ(outcomes[0].version, "v9-by-hand");
  EXPECT_FALSE(outcomes[0].reason.empty());
  EXPECT_EQ(registry.failed_reloads(), 1u);
  // Reported once: the next reloads are clean.
  for (int i = 0; i < 2; ++i) {
    outcomes.clear();
    EXPECT_TRUE(registry.Reload(&outcomes).ok());
    EXPECT_TRUE(outcomes.empty());
  }
  EXPECT_EQ(registry.failed_reloads(), 1u);
  // A newer good version (it sorts below the damaged one) is swapped in
  // and the reload is clean.
  const std::string v1 = WriteVersion("default");
  outcomes.clear();
  EXPECT_TRUE(registry.Reload(&outcomes).ok());
  EXPECT_EQ((*registry.Find(""))->set.version, v1);
  ASSERT_EQ(outcomes.size(), 1u);
  EXPECT_TRUE(outcomes[0].loaded);
  EXPECT_EQ(registry.failed_reloads(), 1u);
  EXPECT_EQ(registry.reloads(), 2u);
}

TEST_F(ModelRegistryTest, ADamagedNewVersionAboveAGoodNewOneIsReported) {
  ModelRegistry registry = Registry();
  ASSERT_TRUE(registry.Reload().ok());
  const std::string good = WriteVersion("default");
  const std::string bad = WriteVersion("default");
  Truncate(root_, "default", bad);
  std::vector<VersionOutcome> outcomes;
  EXPECT_TRUE(registry.Reload(&outcomes).ok());
  EXPECT_EQ((*registry.Find(""))->set.version, good);
  ASSERT_EQ(outcomes.size(), 2u);
  EXPECT_EQ(outcomes[0].version, bad);
  EXPECT_FALSE(outcomes[0].loaded);
  EXPECT_EQ(outcomes[1].version, good);
  EXPECT_TRUE(outcomes[1].loaded);
  EXPECT_EQ(registry.failed_reloads(), 0u);
}

}  // namespace
}  // namespace wentwrong::service
