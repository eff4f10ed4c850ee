#include "engine/train/train.h"

#include <numeric>

#include "engine/identify/registry.h"
#include "engine/model/bundle_file.h"
#include "engine/train/params.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/engine/train/toy_dataset.h"

namespace wentwrong::train {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;
using ::testing::StartsWith;

std::vector<int> Indices(const Dataset& d) {
  std::vector<int> all(d.episodes.size());
  std::iota(all.begin(), all.end(), 0);
  return all;
}

TEST(ToyDatasetTest, IsValid) {
  const Dataset d = testing::ToyDataset();
  for (const Episode& e : d.episodes) {
    EXPECT_TRUE(ValidateEpisode(d.info, e, e.info.id()).ok());
  }
}

TEST(TrainEngineTest, BundleIsCompleteAndLabelsTheTrainingData) {
  const Dataset d = testing::ToyDataset();
  TrainOptions options;
  options.seed = 5;
  options.params = {{"max_iterations", "60"}};
  int calls = 0;
  options.progress = [&](const TrainProgress&) { ++calls; };
  absl::StatusOr<TrainResult> r =
      TrainEngine(d, Indices(d), "crf-lbfgs", options);
  ASSERT_TRUE(r.ok()) << r.status();
  const v1::ModelBundle& b = r->bundle;
  EXPECT_TRUE(model::ValidateBundle(b).ok());
  EXPECT_EQ(b.engine(), "crf-lbfgs");
  EXPECT_THAT(b.classes(), ElementsAre("SAFE", "UP", "DOWN"));
  EXPECT_EQ(b.schema().encoder(), "generic/v2");
  EXPECT_EQ(b.provenance().data_name(), "toy");
  EXPECT_THAT(b.provenance().data_hash(), StartsWith("fnv1a64:"));
  EXPECT_EQ(b.provenance().train_episodes(), 18u);
  EXPECT_EQ(b.provenance().seed(), 5u);
  EXPECT_GT(b.provenance().train_seconds(), 0);
  EXPECT_THAT(b.provenance().created_at(), HasSubstr("T"));
  EXPECT_THAT(b.provenance().tool_version(), StartsWith("wentwrong "));
  EXPECT_EQ(static_cast<int>(r->curve.size()), calls);
  ASSERT_FALSE(r->curve.empty());
  EXPECT_EQ(b.provenance().epochs(),
            static_cast<uint32_t>(r->curve.back().epoch));
  EXPECT_TRUE(b.provenance().metrics().contains("train_f1"));

  // The bundle loads and labels the (easy) training episodes well.
  absl::StatusOr<std::unique_ptr<Engine>> engine = LoadEngine(b);
  ASSERT_TRUE(engine.ok()) << engine.status();
  absl::StatusOr<std::vector<LabelledSequence>> seqs =
      EncodeEpisodes(b, d, Indices(d));
  ASSERT_TRUE(seqs.ok()) << seqs.status();
  int right = 0, total = 0;
  for (const LabelledSequence& s : *seqs) {
    absl::StatusOr<Labelling> l = (*engine)->Label(s.x);
    ASSERT_TRUE(l.ok());
    for (size_t t = 0; t < s.y.size(); ++t) right += l->labels[t] == s.y[t];
    total += static_cast<int>(s.y.size());
  }
  EXPECT_GT(static_cast<double>(right) / total, 0.9);
}

TEST(TrainEngineTest, SchemaIsFittedOnTheTrainingEpisodesOnly) {
  const Dataset d = testing::ToyDataset();
  TrainOptions options;
  options.params = {{"iterations", "2"}};
  // Only SAFE and UP episodes: "b" never rises, so its mean stays near 0.
  std::vector<int> some = {0, 1, 2, 6, 7, 8};
  absl::StatusOr<TrainResult> r = TrainEngine(d, some, "hmm", options);
  ASSERT_TRUE(r.ok()) << r.status();
  absl::StatusOr<TrainResult> all = TrainEngine(d, Indices(d), "hmm", options);
  ASSERT_TRUE(all.ok());
  double mean_some = 0, mean_all = 0;
  for (int i = 0; i < r->bundle.schema().features_size(); ++i) {
    if (r->bundle.schema().features(i).name() == "b") {
      mean_some = r->bundle.schema().features(i).mean();
      mean_all = all->bundle.schema().features(i).mean();
    }
  }
  EXPECT_LT(std::abs(mean_some), 0.3);
  EXPECT_GT(mean_all, 0.4);
  EXPECT_NE(r->bundle.provenance().data_hash(),
            all->bundle.provenance().data_hash());
}

TEST(TrainEngineTest, BadInputsAreRefused) {
  const Dataset d = testing::ToyDataset();
  EXPECT_EQ(TrainEngine(d, {0}, "nope", {}).status().code(),
            absl::StatusCode::kNotFound);
  EXPECT_THAT(TrainEngine(d, {}, "hmm", {}).status().message(),
              HasSubstr("no training episodes"));
  EXPECT_THAT(TrainEngine(d, {0, 99}, "hmm", {}).status().message(),
              HasSubstr("index 99"));
  EXPECT_THAT(TrainEngine(d, {1, 1}, "hmm", {}).status().message(),
              HasSubstr("ep1 listed twice"));
  TrainOptions bad;
  bad.params = {{"no_such_key", "1"}};
  EXPECT_FALSE(TrainEngine(d, {0, 7}, "hmm", bad).ok());
}

TEST(EncodeEpisodesTest, UnknownLabelIsNamed) {
  Dataset d = testing::ToyDataset();
  absl::StatusOr<TrainResult> r = TrainEngine(d, Indices(d), "hmm", {});
  ASSERT_TRUE(r.ok()) << r.status();
  d.episodes[2].steps[5].set_label("SIDEWAYS");
  absl::StatusOr<std::vector<LabelledSequence>> s =
      EncodeEpisodes(r->bundle, d, {2});
  EXPECT_THAT(s.status().message(), HasSubstr("episode ep2 step 5"));
  EXPECT_THAT(s.status().message(), HasSubstr("SIDEWAYS"));
}

TEST(HashEpisodesTest, DependsOnContentAndOrder) {
  Dataset d = testing::ToyDataset();
  const std::string h = HashEpisodes(d, {0, 1});
  EXPECT_EQ(h, HashEpisodes(d, {0, 1}));
  EXPECT_NE(h, HashEpisodes(d, {1, 0}));
  (*d.episodes[1]
        .steps[0]
        .mutable_observation()
        ->mutable_generic()
        ->mutable_numeric())["a"] += 1e-9;
  EXPECT_NE(h, HashEpisodes(d, {0, 1}));
}

TEST(ResolveParamsTest, RoutesKeysToTheEnginesThatDeclareThem) {
  absl::StatusOr<std::map<std::string, ParamMap>> p = ResolveParams(
      {{"epochs", "3"}, {"hmm.iterations", "4"}}, {"lstm", "hmm", "crf-arow"});
  ASSERT_TRUE(p.ok()) << p.status();
  EXPECT_EQ((*p)["lstm"].at("epochs"), "3");
  EXPECT_EQ((*p)["crf-arow"].at("epochs"), "3");
  EXPECT_FALSE((*p)["hmm"].contains("epochs"));
  EXPECT_EQ((*p)["hmm"].at("iterations"), "4");
  EXPECT_THAT(ResolveParams({{"bogus", "1"}}, {"lstm"}).status().message(),
              HasSubstr("bogus"));
  EXPECT_THAT(
      ResolveParams({{"hmm.iterations", "1"}}, {"lstm"}).status().message(),
      HasSubstr("not among"));
}

}  // namespace
}  // namespace wentwrong::train
