// The forest engine: it learns a planted signal, Step equals Label, its
// bundle round-trips, every flipped bit of the bundle file is refused and
// damaged trees are refused naming the parameter.
#include <cmath>
#include <numeric>
#include <string>
#include <vector>

#include "engine/identify/forest/forest_engine.h"
#include "engine/identify/forest/forest_model.h"
#include "engine/identify/registry.h"
#include "engine/model/bundle_file.h"
#include "engine/train/train.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/engine/train/toy_dataset.h"

namespace wentwrong {
namespace {

using ::testing::HasSubstr;

v1::ModelBundle Trained(const Dataset& d, ParamMap params = {}) {
  std::vector<int> all(d.episodes.size());
  std::iota(all.begin(), all.end(), 0);
  TrainOptions options;
  options.params = std::move(params);
  auto result = train::TrainEngine(d, all, "forest", options);
  EXPECT_TRUE(result.ok()) << result.status();
  return result->bundle;
}

TEST(ForestEngineTest, IsRegisteredAndInAll) {
  ASSERT_TRUE(FindEngineKind("forest").ok());
  auto all = ParseEngineList("all");
  ASSERT_TRUE(all.ok());
  EXPECT_THAT(*all, ::testing::Contains("forest"));
}

TEST(ForestEngineTest, LearnsThePlantedSignalAndStepsAsItLabels) {
  const Dataset d = testing::ToyDataset(8, 30);
  const v1::ModelBundle bundle = Trained(d);
  EXPECT_EQ(bundle.engine(), "forest");
  EXPECT_EQ(bundle.hyperparameters().at("trees"), 100);
  EXPECT_GT(bundle.provenance().metrics().at("train_f1"), 0.9);
  auto engine = LoadEngine(bundle);
  ASSERT_TRUE(engine.ok()) << engine.status();
  auto test =
      train::EncodeEpisodes(bundle, testing::ToyDataset(3, 30, 99), {0, 3, 6});
  ASSERT_TRUE(test.ok()) << test.status();
  int right = 0, steps = 0;
  for (const LabelledSequence& s : *test) {
    auto labelled = (*engine)->Label(s.x);
    ASSERT_TRUE(labelled.ok());
    auto state = (*engine)->NewState();
    std::vector<float> probs((*engine)->num_classes());
    for (Eigen::Index t = 0; t < s.x.rows(); ++t) {
      state->Step(s.x.row(t).data(), probs.data());
      float sum = 0;
      for (int k = 0; k < (*engine)->num_classes(); ++k) {
        EXPECT_EQ(probs[k], labelled->posteriors(t, k));
        sum += probs[k];
      }
      EXPECT_NEAR(sum, 1.0f, 1e-5);
      right += labelled->labels[t] == s.y[t];
      ++steps;
    }
  }
  EXPECT_GT(right, 0.85 * steps);
}

// Serving walks the packed layout; it must vote exactly as the arrays do,
// on the training rows and on inputs nowhere near them.
TEST(ForestEngineTest, ThePackedForestPredictsExactlyAsTheArrays) {
  const Dataset d = testing::ToyDataset(8, 30);
  const v1::ModelBundle bundle = Trained(d);
  auto engine = LoadEngine(bundle);
  ASSERT_TRUE(engine.ok()) << engine.status();
  const int features = (*engine)->num_features();
  const int classes = (*engine)->num_classes();
  absl::StatusOr<forest::ForestModel> arrays =
      forest::ReadForest(bundle, features, classes);
  ASSERT_TRUE(arrays.ok()) << arrays.status();
  const forest::PackedForest packed(*arrays);
  std::vector<float> x(static_cast<size_t>(features));
  std::vector<float> want(static_cast<size_t>(classes));
  std::vector<float> got(static_cast<size_t>(classes));
  uint32_t seed = 12345;
  for (int row = 0; row < 2000; ++row) {
    for (float& v : x) {
      seed = seed * 1664525u + 1013904223u;
      v = (static_cast<float>(seed >> 8) / (1 << 24) - 0.5f) * 8;
    }
    arrays->Predict(x.data(), want.data());
    packed.Predict(x.data(), got.data());
    ASSERT_EQ(got, want) << "row " << row;
  }
}

TEST(ForestEngineTest, BadParametersAreNamed) {
  const Dataset d = testing::ToyDataset(2, 10);
  std::vector<int> all(d.episodes.size());
  std::iota(all.begin(), all.end(), 0);
  TrainOptions options;
  options.params = {{"depth", "3"}};
  auto r = train::TrainEngine(d, all, "forest", options);
  EXPECT_THAT(std::string(r.status().message()),
              HasSubstr("unknown forest parameter \"depth\""));
  options.params = {{"trees", "0"}};
  r = train::TrainEngine(d, all, "forest", options);
  EXPECT_THAT(std::string(r.status().message()), HasSubstr("trees=\"0\""));
}

TEST(ForestEngineTest, BundleRoundTripsAndEveryFlippedBitIsRefused) {
  const Dataset d = testing::ToyDataset(3, 12);
  const v1::ModelBundle bundle =
      Trained(d, {{"trees", "3"}, {"max_depth", "3"}});
  auto bytes = model::EncodeBundle(bundle);
  ASSERT_TRUE(bytes.ok()) << bytes.status();
  auto decoded = model::DecodeBundle(*bytes, "forest.pb");
  ASSERT_TRUE(decoded.ok()) << decoded.status();
  auto engine = LoadEngine(*decoded);
  ASSERT_TRUE(engine.ok()) << engine.status();
  auto original = LoadEngine(bundle);
  ASSERT_TRUE(original.ok());
  auto x = train::EncodeEpisodes(bundle, d, {4});
  ASSERT_TRUE(x.ok());
  auto a = (*engine)->Label((*x)[0].x);
  auto b = (*original)->Label((*x)[0].x);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(a->posteriors, b->posteriors);
  for (size_t i = 0; i < bytes->size(); ++i) {
    for (int bit = 0; bit < 8; ++bit) {
      std::string bad = *bytes;
      bad[i] = static_cast<char>(bad[i] ^ (1 << bit));
      auto refused = model::DecodeBundle(bad, "forest.pb");
      ASSERT_FALSE(refused.ok()) << "byte " << i << " bit " << bit;
    }
  }
}

TEST(ForestEngineTest, DamagedTreesAreRefusedNamingTheParameter) {
  const Dataset d = testing::ToyDataset(3, 12);
  const v1::ModelBundle good = Trained(d, {{"trees", "4"}});
  auto refused = [&](void (*damage)(v1::ModelBundle*), const char* part) {
    v1::ModelBundle b = good;
    damage(&b);
    auto engine = forest::LoadForestEngine(b);
    ASSERT_FALSE(engine.ok()) << part;
    EXPECT_THAT(std::string(engine.status().message()), HasSubstr(part));
  };
  // Node 0 is the first tree's root, an inner node on this data.
  refused(
      [](v1::ModelBundle* b) {
        b->mutable_parameters()->at("node_var").set_values(0, 99);
      },
      "\"node_var\"[0] is not one of the");
  refused(
      [](v1::ModelBundle* b) {
        b->mutable_parameters()->at("node_left").set_values(0, 0);
      },
      "reached twice");
  refused(
      [](v1::ModelBundle* b) {
        b->mutable_parameters()->at("node_right").set_values(0, 1e6);
      },
      "\"node_right\"[0] is not a node");
  refused(
      [](v1::ModelBundle* b) {
        b->mutable_parameters()->at("node_threshold").set_values(0, NAN);
      },
      "\"node_threshold\"[0] is not finite");
  refused(
      [](v1::ModelBundle* b) {
        auto& c = b->mutable_parameters()->at("node_class");
        for (int i = 0; i < c.values_size(); ++i) {
          if (c.values(i) >= 0) c.set_values(i, 7);
        }
      },
      "is not one of the 3 classes");
  refused(
      [](v1::ModelBundle* b) {
        b->mutable_parameters()->at("roots").set_values(1, 0.5);
      },
      "\"roots\"[1] is 0.5, not an index");
  refused([](v1::ModelBundle* b) { b->mutable_parameters()->erase("roots"); },
          "\"roots\" is missing");
  refused(
      [](v1::ModelBundle* b) {
        b->mutable_parameters()->at("node_left").add_values(1);
      },
      "not a vector");
  refused([](v1::ModelBundle* b) { b->set_engine("hmm"); }, "want \"forest\"");
}

}  // namespace
}  // namespace wentwrong
