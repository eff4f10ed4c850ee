#include "engine/model/loader.h"

#include <filesystem>
#include <numeric>

#include "engine/train/train.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/engine/train/toy_dataset.h"

namespace wentwrong::model {
namespace {

namespace fs = std::filesystem;
using ::testing::ElementsAre;
using ::testing::HasSubstr;

class LoaderTest : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = fs::temp_directory_path() /
            ("ww_loader_test_" + std::to_string(::getpid()) + "_" +
             ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(root_);
    const Dataset d = testing::ToyDataset();
    std::vector<int> all(d.episodes.size());
    std::iota(all.begin(), all.end(), 0);
    TrainOptions o;
    o.params = {{"max_iterations", "20"}};
    absl::StatusOr<TrainResult> crf =
        train::TrainEngine(d, all, "crf-lbfgs", o);
    ASSERT_TRUE(crf.ok()) << crf.status();
    absl::StatusOr<TrainResult> hmm = train::TrainEngine(d, all, "hmm", {});
    ASSERT_TRUE(hmm.ok()) << hmm.status();
    crf_ = crf->bundle;
    hmm_ = hmm->bundle;
  }
  void TearDown() override { fs::remove_all(root_); }

  std::string Write(const std::vector<v1::ModelBundle>& bundles) {
    absl::StatusOr<VersionWriter> w = VersionWriter::Begin(root_, "m");
    EXPECT_TRUE(w.ok());
    for (const v1::ModelBundle& b : bundles) EXPECT_TRUE(w->Add(b).ok());
    EXPECT_TRUE(w->Commit().ok());
    return w->version();
  }

  fs::path root_;
  v1::ModelBundle crf_, hmm_;
};

TEST_F(LoaderTest, LoadsTheNewestVersionIntoEngines) {
  Write({hmm_});
  const std::string v = Write({hmm_, crf_});
  absl::StatusOr<LoadedModelSet> set = LoadModelSet(root_, "m");
  ASSERT_TRUE(set.ok()) << set.status();
  EXPECT_EQ(set->version, v);
  EXPECT_THAT(set->classes, ElementsAre("SAFE", "UP", "DOWN"));
  ASSERT_EQ(set->engines.size(), 2u);
  ASSERT_NE(set->Find("crf-lbfgs"), nullptr);
  EXPECT_EQ(set->Find("crf-lbfgs")->num_classes(), 3);
  EXPECT_EQ(set->Find("hmm")->num_features(), set->schema.features_size());
  EXPECT_EQ(set->Find("lstm"), nullptr);
}

TEST_F(LoaderTest, VersionWithAnUnloadableBundleIsSkipped) {
  const std::string good = Write({hmm_});
  v1::ModelBundle broken = crf_;
  // Consistent on disk but not for the engine: its weights are gone.
  broken.mutable_parameters()->clear();
  Write({hmm_, broken});
  std::vector<std::pair<std::string, std::string>> skipped;
  absl::StatusOr<LoadedModelSet> set = LoadModelSet(root_, "m", {}, &skipped);
  ASSERT_TRUE(set.ok()) << set.status();
  EXPECT_EQ(set->version, good);
  ASSERT_EQ(skipped.size(), 1u);
  EXPECT_THAT(skipped[0].second, HasSubstr("crf-lbfgs.pb"));
}

// A sound classifier's bundle (sound.pb) is kept aside, not loaded as an
// identification engine; alone it is not a servable set.
TEST_F(LoaderTest, SoundBundleIsKeptAside) {
  v1::ModelBundle sound = hmm_;
  sound.set_engine(kSoundBundleEngine);
  sound.mutable_parameters()->clear();
  (*sound.mutable_blobs())["svm"] = "opaque to the loader";
  Write({hmm_, sound});
  absl::StatusOr<LoadedModelSet> set = LoadModelSet(root_, "m");
  ASSERT_TRUE(set.ok()) << set.status();
  ASSERT_EQ(set->engines.size(), 1u);
  EXPECT_EQ(set->engines[0]->name(), "hmm");
  ASSERT_TRUE(set->sound_bundle.has_value());
  EXPECT_EQ(set->sound_bundle->blobs().at("svm"), "opaque to the loader");
  EXPECT_FALSE(set->detector_bundle.has_value());

  ModelSetVersion only;
  only.dir = root_ / "m" / "x";
  only.bundles = {sound};
  absl::StatusOr<LoadedModelSet> alone = LoadEngines(only);
  EXPECT_EQ(alone.status().code(), absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace wentwrong::model
