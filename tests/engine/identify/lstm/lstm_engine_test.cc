// The "lstm" engine through its registry entry: training on a planted
// problem that needs memory, online Step() against whole-history Label(),
// bundle round trips and refusals, determinism across thread counts, and
// refusal of bad params and training sets.
#include <gtest/gtest.h>

#include <random>
#include <string>
#include <vector>

#include "engine/identify/lstm/lstm_engine.h"
#include "engine/identify/lstm/lstm_trainer.h"

namespace wentwrong::lstm {
namespace {

constexpr int kFeatures = 4;

// Safe until a cue at a random step; the cue (feature 0 for class 1,
// feature 1 for class 2) lasts one step, then only a shared "anomaly"
// feature 2 stays on: telling the classes apart needs memory of the cue.
TrainingSet Planted(int episodes, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<float> noise(0, 0.1f);
  TrainingSet data;
  data.classes = {"safe", "left", "right"};
  data.num_features = kFeatures;
  for (int e = 0; e < episodes; ++e) {
    const int steps = 20 + static_cast<int>(rng() % 11);
    const int cause = 1 + static_cast<int>(rng() % 2);
    const int cue = 4 + static_cast<int>(rng() % (steps - 10));
    LabelledSequence seq;
    seq.id = "planted-" + std::to_string(e);
    seq.x.resize(steps, kFeatures);
    seq.y.resize(steps);
    for (int t = 0; t < steps; ++t) {
      for (int k = 0; k < kFeatures; ++k) seq.x(t, k) = noise(rng);
      seq.x(t, 3) += static_cast<float>(t % 5) / 5;  // a nuisance rhythm
      if (t == cue) seq.x(t, cause - 1) += 1;
      if (t >= cue) seq.x(t, 2) += 1;
      seq.y[t] = t >= cue ? cause : 0;
    }
    data.sequences.push_back(std::move(seq));
  }
  return data;
}

TrainOptions Options(ParamMap params, int threads = 2) {
  TrainOptions o;
  o.seed = 3;
  o.threads = threads;
  o.params = std::move(params);
  return o;
}

const ParamMap kSmall = {
    {"hidden", "12"}, {"epochs", "150"}, {"lr", "0.02"}, {"batch", "8"}};

std::unique_ptr<Engine> Load(const v1::ModelBundle& bundle) {
  absl::StatusOr<std::unique_ptr<Engine>> engine = Kind().load(bundle);
  EXPECT_TRUE(engine.ok()) << engine.status();
  return engine.ok() ? *std::move(engine) : nullptr;
}

TEST(LstmEngineTest, LearnsAPlantedProblemThatNeedsMemory) {
  const TrainingSet train = Planted(48, 1);
  std::vector<TrainProgress> seen;
  TrainOptions o = Options(kSmall);
  o.progress = [&](const TrainProgress& p) { seen.push_back(p); };
  absl::StatusOr<TrainResult> result = Kind().train(train, o);
  ASSERT_TRUE(result.ok()) << result.status();
  ASSERT_EQ(seen.size(), 150u);
  EXPECT_EQ(seen.back().epoch, 150);
  EXPECT_EQ(seen.back().remaining_seconds, 0);
  EXPECT_LT(seen.back().loss, seen.front().loss / 4);
  EXPECT_GT(seen.back().f1, 0.95);
  EXPECT_EQ(result->curve.size(), 150u);

  std::unique_ptr<Engine> engine = Load(result->bundle);
  ASSERT_NE(engine, nullptr);
  long right = 0, total = 0;
  for (const LabelledSequence& seq : Planted(40, 2).sequences) {
    absl::StatusOr<Labelling> l = engine->Label(seq.x);
    ASSERT_TRUE(l.ok()) << l.status();
    for (size_t t = 0; t < seq.y.size(); ++t) {
      right += l->labels[t] == seq.y[t];
      ++total;
    }
  }
  EXPECT_GT(static_cast<double>(right) / total, 0.95);
}

TEST(LstmEngineTest, StepGivesTheProbabilitiesOfLabel) {
  absl::StatusOr<TrainResult> result =
      Kind().train(Planted(8, 4), Options({{"hidden", "20"}, {"epochs", "3"}}));
  ASSERT_TRUE(result.ok()) << result.status();
  std::unique_ptr<Engine> engine = Load(result->bundle);
  ASSERT_NE(engine, nullptr);
  EXPECT_EQ(engine->name(), "lstm");
  EXPECT_EQ(engine->num_features(), kFeatures);
  EXPECT_EQ(engine->classes(),
            (std::vector<std::string>{"safe", "left", "right"}));
  for (const LabelledSequence& seq : Planted(3, 5).sequences) {
    absl::StatusOr<Labelling> l = engine->Label(seq.x);
    ASSERT_TRUE(l.ok());
    std::unique_ptr<EngineState> state = engine->NewState();
    std::vector<float> probs(3);
    for (int t = 0; t < seq.x.rows(); ++t) {
      state->Step(seq.x.row(t).data(), probs.data());
      float sum = 0;
      for (int k = 0; k < 3; ++k) {
        EXPECT_NEAR(probs[k], l->posteriors(t, k), 1e-6) << "step " << t;
        sum += probs[k];
      }
      EXPECT_NEAR(sum, 1, 1e-5);
    }
  }
}

TEST(LstmEngineTest, BundleSurvivesSerialisation) {
  absl::StatusOr<TrainResult> result =
      Kind().train(Planted(6, 6), Options({{"hidden", "5"}, {"epochs", "2"}}));
  ASSERT_TRUE(result.ok()) << result.status();
  const v1::ModelBundle& bundle = result->bundle;
  EXPECT_EQ(bundle.engine(), "lstm");
  EXPECT_EQ(bundle.classes_size(), 3);
  EXPECT_EQ(bundle.parameters().at("lstm.weight_ih_l0").shape(0), 20);
  EXPECT_EQ(bundle.parameters().at("lstm.weight_ih_l0").shape(1), kFeatures);
  EXPECT_EQ(bundle.hyperparameters().at("hidden"), 5);
  EXPECT_EQ(bundle.hyperparameters().at("epochs"), 2);
  EXPECT_EQ(bundle.hyperparameters().at("lr"), 0.001);

  std::string bytes;
  ASSERT_TRUE(bundle.SerializeToString(&bytes));
  v1::ModelBundle parsed;
  ASSERT_TRUE(parsed.ParseFromString(bytes));
  std::unique_ptr<Engine> a = Load(bundle), b = Load(parsed);
  ASSERT_NE(a, nullptr);
  ASSERT_NE(b, nullptr);
  const FeatureMatrix x = Planted(1, 7).sequences[0].x;
  EXPECT_EQ(a->Label(x)->posteriors, b->Label(x)->posteriors);
}

// The error message of loading `bundle`, which must fail.
std::string LoadError(const v1::ModelBundle& bundle) {
  absl::StatusOr<std::unique_ptr<Engine>> engine = LoadLstm(bundle);
  EXPECT_FALSE(engine.ok());
  if (engine.ok()) return "";
  EXPECT_EQ(engine.status().code(), absl::StatusCode::kInvalidArgument);
  return std::string(engine.status().message());
}

TEST(LstmEngineTest, InconsistentBundlesAreRefusedNamingTheParameter) {
  absl::StatusOr<TrainResult> result =
      Kind().train(Planted(4, 8), Options({{"hidden", "3"}, {"epochs", "1"}}));
  ASSERT_TRUE(result.ok());
  const v1::ModelBundle good = result->bundle;

  v1::ModelBundle b = good;
  b.mutable_parameters()->at("lstm.weight_hh_l0").set_shape(1, 4);
  EXPECT_NE(LoadError(b).find("lstm.weight_hh_l0"), std::string::npos);

  b = good;
  b.mutable_parameters()->erase("linear.bias");
  EXPECT_NE(LoadError(b).find("linear.bias"), std::string::npos);

  b = good;
  b.mutable_parameters()->at("lstm.bias_ih_l0").mutable_values()->RemoveLast();
  EXPECT_NE(LoadError(b).find("lstm.bias_ih_l0"), std::string::npos);

  b = good;
  b.add_classes("extra");
  EXPECT_NE(LoadError(b).find("linear.weight"), std::string::npos);

  b = good;
  (*b.mutable_hyperparameters())["input"] = 5;
  EXPECT_NE(LoadError(b).find("lstm.weight_ih_l0"), std::string::npos);

  b = good;
  b.mutable_schema()->add_features()->set_name("only-one");
  EXPECT_NE(LoadError(b).find("schema"), std::string::npos);

  b = good;
  b.mutable_parameters()->at("linear.weight").set_values(0, NAN);
  EXPECT_NE(LoadError(b).find("not finite"), std::string::npos);

  b = good;
  b.set_engine("hmm");
  EXPECT_NE(LoadError(b).find("engine"), std::string::npos);

  b = good;
  b.mutable_hyperparameters()->erase("hidden");
  EXPECT_NE(LoadError(b).find("hidden"), std::string::npos);
}

TEST(LstmEngineTest, LabelRefusesAHistoryOfTheWrongShape) {
  absl::StatusOr<TrainResult> result =
      Kind().train(Planted(4, 9), Options({{"hidden", "3"}, {"epochs", "1"}}));
  ASSERT_TRUE(result.ok());
  std::unique_ptr<Engine> engine = Load(result->bundle);
  ASSERT_NE(engine, nullptr);
  EXPECT_FALSE(engine->Label(FeatureMatrix(0, kFeatures)).ok());
  EXPECT_FALSE(engine->Label(FeatureMatrix::Zero(3, kFeatures + 1)).ok());
  FeatureMatrix nan = FeatureMatrix::Zero(3, kFeatures);
  nan(1, 2) = NAN;
  EXPECT_FALSE(engine->Label(nan).ok());
}

TEST(LstmEngineTest, SameSeedSameModelWhateverTheThreadCount) {
  const TrainingSet data = Planted(13, 10);
  const ParamMap params = {
      {"hidden", "8"}, {"epochs", "4"}, {"batch", "6"}, {"lanes", "2"}};
  absl::StatusOr<TrainResult> one = Kind().train(data, Options(params, 1));
  absl::StatusOr<TrainResult> two = Kind().train(data, Options(params, 2));
  absl::StatusOr<TrainResult> again = Kind().train(data, Options(params, 2));
  ASSERT_TRUE(one.ok() && two.ok() && again.ok());
  for (const auto& [name, tensor] : one->bundle.parameters()) {
    const v1::Tensor& other = two->bundle.parameters().at(name);
    ASSERT_EQ(tensor.values_size(), other.values_size()) << name;
    for (int k = 0; k < tensor.values_size(); ++k) {
      ASSERT_EQ(tensor.values(k), other.values(k)) << name << "[" << k << "]";
      ASSERT_EQ(tensor.values(k),
                again->bundle.parameters().at(name).values(k));
    }
  }
  TrainOptions other_seed = Options(params, 2);
  other_seed.seed = 4;
  absl::StatusOr<TrainResult> different = Kind().train(data, other_seed);
  ASSERT_TRUE(different.ok());
  EXPECT_NE(different->bundle.parameters().at("linear.weight").values(0),
            one->bundle.parameters().at("linear.weight").values(0));
}

TEST(LstmEngineTest, ClassWeightingChangesTheLossAndIsRecorded) {
  const TrainingSet data = Planted(8, 13);
  // One minibatch per epoch: the first loss comes before any update.
  const ParamMap plain = {{"hidden", "6"}, {"epochs", "2"}, {"batch", "8"}};
  ParamMap weighted = plain;
  weighted["weighted"] = "1";
  absl::StatusOr<TrainResult> a = Kind().train(data, Options(plain));
  absl::StatusOr<TrainResult> b = Kind().train(data, Options(weighted));
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(a->bundle.hyperparameters().at("weighted"), 0);
  EXPECT_EQ(b->bundle.hyperparameters().at("weighted"), 1);
  // Same seed and data: only the weighting differs.
  EXPECT_EQ(a->curve[0].loss, b->curve[0].loss);
  EXPECT_NE(a->curve[1].loss, b->curve[1].loss);
}

TEST(LstmEngineTest, BadParamsAreRefusedNamingTheKey) {
  const TrainingSet data = Planted(2, 11);
  for (const auto& [key, value] :
       std::vector<std::pair<std::string, std::string>>{{"hiden", "4"},
                                                        {"hidden", "0"},
                                                        {"epochs", "x"},
                                                        {"lr", "-1"},
                                                        {"clip", "nan"},
                                                        {"batch", "0"},
                                                        {"lanes", "1.5"},
                                                        {"weighted", "2"}}) {
    absl::StatusOr<TrainResult> r = Kind().train(data, Options({{key, value}}));
    ASSERT_FALSE(r.ok()) << key << "=" << value;
    EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_NE(r.status().message().find(key), std::string::npos)
        << r.status().message();
  }
  EXPECT_EQ(Kind().params_help.size(), 7u);
}

TEST(LstmEngineTest, BadTrainingSetsAreRefusedNamingTheEpisode) {
  TrainingSet data = Planted(3, 12);
  data.sequences[1].y[4] = 3;
  absl::StatusOr<TrainResult> r = Kind().train(data, Options({}));
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("planted-1"), std::string::npos);

  data = Planted(3, 12);
  data.sequences[2].x(0, 0) = NAN;
  r = Kind().train(data, Options({}));
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("planted-2"), std::string::npos);

  data = Planted(3, 12);
  data.sequences[0].x.resize(0, kFeatures);
  data.sequences[0].y.clear();
  EXPECT_FALSE(Kind().train(data, Options({})).ok());

  data = Planted(3, 12);
  data.num_features = 5;
  EXPECT_FALSE(Kind().train(data, Options({})).ok());

  data.sequences.clear();
  EXPECT_FALSE(Kind().train(data, Options({})).ok());
}

}  // namespace
}  // namespace wentwrong::lstm
