// Both CRF engines through the registry's interface: training on a planted
// problem, online and whole-history inference, and bundles.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <random>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "engine/identify/crf/crf_engine.h"
#include "engine/identify/crf/crf_kinds.h"

namespace wentwrong::crf {
namespace {

using ::testing::HasSubstr;

// Labels follow a sticky chain over three classes; feature 0 is the label's
// level plus noise (the CRF sees it through its bins), feature 1 is noise and
// feature 2 a random indicator.
TrainingSet Planted(int sequences, int T, uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> noise(0.0f, 0.45f), wide(0.0f, 1.0f);
  std::bernoulli_distribution stay(0.92), coin(0.3);
  std::uniform_int_distribution<int> other(1, 2);
  TrainingSet set;
  set.classes = {"safe", "up", "down"};
  set.num_features = 3;
  const float level[] = {0.0f, 1.5f, -1.5f};
  for (int s = 0; s < sequences; ++s) {
    LabelledSequence seq;
    seq.id = absl::StrCat("s", s);
    seq.x.resize(T, 3);
    int y = 0;
    for (int t = 0; t < T; ++t) {
      if (t > 0 && !stay(rng)) y = (y + other(rng)) % 3;
      seq.y.push_back(y);
      seq.x(t, 0) = level[y] + noise(rng);
      seq.x(t, 1) = wide(rng);
      seq.x(t, 2) = coin(rng) ? 1.0f : 0.0f;
    }
    set.sequences.push_back(std::move(seq));
  }
  return set;
}

double Accuracy(const Engine& engine, const TrainingSet& test) {
  int64_t right = 0, total = 0;
  for (const LabelledSequence& s : test.sequences) {
    auto labelling = engine.Label(s.x);
    EXPECT_TRUE(labelling.ok()) << labelling.status();
    if (!labelling.ok()) return 0;
    for (size_t t = 0; t < s.y.size(); ++t) {
      right += labelling->labels[t] == s.y[t];
      ++total;
    }
  }
  return static_cast<double>(right) / total;
}

std::unique_ptr<Engine> TrainAndLoad(const EngineKind& kind,
                                     const TrainingSet& set, ParamMap params,
                                     std::vector<TrainProgress>* seen) {
  TrainOptions options;
  options.params = std::move(params);
  options.progress = [seen](const TrainProgress& p) { seen->push_back(p); };
  auto result = kind.train(set, options);
  EXPECT_TRUE(result.ok()) << result.status();
  if (!result.ok()) return nullptr;
  EXPECT_EQ(result->bundle.engine(), kind.name);
  EXPECT_EQ(result->curve.size(), seen->size());
  auto engine = kind.load(result->bundle);
  EXPECT_TRUE(engine.ok()) << engine.status();
  return engine.ok() ? std::move(engine).value() : nullptr;
}

TEST(CrfEngineTest, LbfgsRecoversPlantedLabelling) {
  const TrainingSet train = Planted(30, 60, 1), test = Planted(10, 60, 2);
  std::vector<TrainProgress> seen;
  auto engine = TrainAndLoad(LbfgsKind(), train, {}, &seen);
  ASSERT_NE(engine, nullptr);
  ASSERT_GE(seen.size(), 2u);
  EXPECT_LT(seen.back().loss, seen.front().loss);
  EXPECT_GT(seen.back().f1, 0.9);
  EXPECT_EQ(engine->name(), "crf-lbfgs");
  EXPECT_EQ(engine->num_features(), 3);
  EXPECT_GT(Accuracy(*engine, test), 0.92);
}

TEST(CrfEngineTest, ArowRecoversPlantedLabelling) {
  const TrainingSet train = Planted(30, 60, 3), test = Planted(10, 60, 4);
  std::vector<TrainProgress> seen;
  auto engine = TrainAndLoad(ArowKind(), train, {{"epochs", "10"}}, &seen);
  ASSERT_NE(engine, nullptr);
  ASSERT_EQ(seen.size(), 10u);
  EXPECT_EQ(seen.back().epochs, 10);
  EXPECT_LT(seen.back().loss, seen.front().loss);
  EXPECT_GT(Accuracy(*engine, test), 0.9);
}

TEST(CrfEngineTest, ArowWithCrfsuiteVarianceUpdateRecoversPlantedLabelling) {
  const TrainingSet train = Planted(30, 60, 3), test = Planted(10, 60, 4);
  std::vector<TrainProgress> seen;
  auto engine =
      TrainAndLoad(ArowKind(), train,
                   {{"epochs", "10"}, {"inverse_variance_update", "1"}}, &seen);
  ASSERT_NE(engine, nullptr);
  EXPECT_GT(Accuracy(*engine, test), 0.9);
}

TEST(CrfEngineTest, StepFiltersAndLabelIsConsistent) {
  const TrainingSet train = Planted(10, 40, 5);
  std::vector<TrainProgress> seen;
  auto engine =
      TrainAndLoad(LbfgsKind(), train, {{"max_iterations", "30"}}, &seen);
  ASSERT_NE(engine, nullptr);
  const FeatureMatrix& x = train.sequences[0].x;
  auto state = engine->NewState();
  std::vector<float> probs(3);
  for (int t = 0; t < 12; ++t) {
    state->Step(x.row(t).data(), probs.data());
    // P(y_t | x_0..t) is the last marginal of the history cut after t.
    auto prefix = engine->Label(x.topRows(t + 1));
    ASSERT_TRUE(prefix.ok());
    float sum = 0;
    for (int y = 0; y < 3; ++y) {
      EXPECT_NEAR(probs[y], prefix->posteriors(t, y), 1e-5);
      sum += probs[y];
    }
    EXPECT_NEAR(sum, 1.0f, 1e-5);
  }
  auto whole = engine->Label(x);
  ASSERT_TRUE(whole.ok());
  EXPECT_EQ(whole->posteriors.rows(), x.rows());
  EXPECT_EQ(whole->labels.size(), static_cast<size_t>(x.rows()));
  auto wrong = engine->Label(FeatureMatrix::Zero(4, 2));
  ASSERT_FALSE(wrong.ok());
  EXPECT_EQ(wrong.status().code(), absl::StatusCode::kInvalidArgument);
}

v1::ModelBundle TrainBundle(const EngineKind& kind, ParamMap params) {
  TrainOptions options;
  options.params = std::move(params);
  auto result = kind.train(Planted(8, 30, 6), options);
  EXPECT_TRUE(result.ok()) << result.status();
  return result.ok() ? result->bundle : v1::ModelBundle();
}

TEST(CrfEngineTest, BundleRoundTripGivesIdenticalOutputs) {
  for (const EngineKind& kind : {LbfgsKind(), ArowKind()}) {
    const v1::ModelBundle bundle = TrainBundle(
        kind, kind.name == "crf-arow" ? ParamMap{{"epochs", "3"}} : ParamMap{});
    v1::ModelBundle parsed;
    ASSERT_TRUE(parsed.ParseFromString(bundle.SerializeAsString()));
    auto a = kind.load(bundle);
    auto b = kind.load(parsed);
    ASSERT_TRUE(a.ok() && b.ok());
    const FeatureMatrix x = Planted(1, 50, 7).sequences[0].x;
    auto la = (*a)->Label(x);
    auto lb = (*b)->Label(x);
    ASSERT_TRUE(la.ok() && lb.ok());
    EXPECT_EQ(la->labels, lb->labels);
    EXPECT_EQ(la->posteriors, lb->posteriors);
    auto sa = (*a)->NewState();
    auto sb = (*b)->NewState();
    std::vector<float> pa(3), pb(3);
    for (int t = 0; t < x.rows(); ++t) {
      sa->Step(x.row(t).data(), pa.data());
      sb->Step(x.row(t).data(), pb.data());
      ASSERT_EQ(pa, pb) << kind.name << " step " << t;
    }
  }
}

TEST(CrfEngineTest, HugeWeightsStillGiveProbabilities) {
  // One indicator feature; label 1's bias is 2000 and every transition but
  // 0 -> 0 costs 800 nats.
  auto map = AttributeMap::FromBins({AttributeMap::kIndicator}, {});
  ASSERT_TRUE(map.ok());
  std::vector<double> weights(2 * 2 + 2 * 2, 0.0);
  weights[1] = 2000.0;  // state[bias][1]
  weights[5] = weights[6] = weights[7] = -800.0;
  auto engine = LoadCrfEngine(
      MakeCrfBundle(kArowEngine, {"safe", "anomaly"}, *map, weights));
  ASSERT_TRUE(engine.ok()) << engine.status();
  const FeatureMatrix x = FeatureMatrix::Ones(5, 1);
  auto labelling = (*engine)->Label(x);
  ASSERT_TRUE(labelling.ok());
  for (int t = 0; t < 5; ++t) {
    EXPECT_EQ(labelling->labels[t], 1);
    EXPECT_NEAR(labelling->posteriors(t, 1), 1.0f, 1e-6);
  }
  auto state = (*engine)->NewState();
  float probs[2];
  for (int t = 0; t < 5; ++t) {
    state->Step(x.row(t).data(), probs);
    EXPECT_NEAR(probs[1], 1.0f, 1e-6);
  }
}

TEST(CrfEngineTest, InconsistentBundlesAreRefusedNamingTheParameter) {
  const v1::ModelBundle good =
      TrainBundle(LbfgsKind(), {{"max_iterations", "5"}});
  ASSERT_TRUE(LoadCrfEngine(good).ok());

  v1::ModelBundle wrong = good;
  v1::Tensor& trans = (*wrong.mutable_parameters())["crf.transitions"];
  trans.set_shape(1, 4);
  trans.add_values(0);
  trans.add_values(0);
  trans.add_values(0);
  auto status = LoadCrfEngine(wrong).status();
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(status.message(), HasSubstr("crf.transitions"));

  v1::ModelBundle extra_class = good;
  extra_class.add_classes("extra");
  EXPECT_THAT(LoadCrfEngine(extra_class).status().message(),
              HasSubstr("crf.state"));

  v1::ModelBundle missing = good;
  missing.mutable_parameters()->erase("crf.bin_edges");
  EXPECT_THAT(LoadCrfEngine(missing).status().message(),
              HasSubstr("crf.bin_edges"));

  v1::ModelBundle short_values = good;
  (*short_values.mutable_parameters())["crf.state"]
      .mutable_values()
      ->RemoveLast();
  EXPECT_THAT(LoadCrfEngine(short_values).status().message(),
              HasSubstr("crf.state"));

  v1::ModelBundle schema = good;
  schema.mutable_schema()->add_features()->set_name("only one");
  EXPECT_THAT(LoadCrfEngine(schema).status().message(), HasSubstr("schema"));
}

TEST(CrfEngineTest, ParametersAreCheckedAndDocumented) {
  TrainOptions options;
  options.params = {{"learning_rate", "0.1"}};
  auto unknown = LbfgsKind().train(Planted(2, 10, 8), options);
  ASSERT_FALSE(unknown.ok());
  EXPECT_THAT(unknown.status().message(), HasSubstr("learning_rate"));
  options.params = {{"gamma", "much"}};
  auto bad = ArowKind().train(Planted(2, 10, 8), options);
  ASSERT_FALSE(bad.ok());
  EXPECT_THAT(bad.status().message(), HasSubstr("gamma"));
  options.params = {{"epochs", "0"}};
  EXPECT_FALSE(ArowKind().train(Planted(2, 10, 8), options).ok());

  const v1::ModelBundle bundle = TrainBundle(ArowKind(), {{"variance", "0.5"}});
  EXPECT_EQ(bundle.hyperparameters().at("variance"), 0.5);
  EXPECT_EQ(bundle.hyperparameters().at("gamma"), 1.0);
  EXPECT_THAT(LbfgsKind().params_help,
              ::testing::Contains(HasSubstr("c2 (1)")));
  EXPECT_THAT(ArowKind().params_help,
              ::testing::Contains(HasSubstr("epochs (100)")));
}

}  // namespace
}  // namespace wentwrong::crf
