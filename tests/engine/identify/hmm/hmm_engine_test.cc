#include "engine/identify/hmm/hmm_engine.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <random>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "engine/identify/hmm/hmm_params.h"
#include "engine/identify/vote.h"

namespace wentwrong::hmm {
namespace {

constexpr int kContinuous = 3;
constexpr int kIndicators = 3;
constexpr int kOneHot = 3;  // one group
constexpr int kFeatures = kContinuous + kIndicators + kOneHot;

// An episode of `cause` (0: safe): noise until the onset, then class k
// raises continuous feature k-1 and indicator k-1 and favours member k-1 of
// the one-hot group (before the onset: member 0 mostly).
LabelledSequence MakeEpisode(int cause, std::mt19937* rng, int id) {
  std::uniform_int_distribution<int> length(60, 100);
  std::normal_distribution<double> noise(0, 1);
  std::uniform_real_distribution<double> u(0, 1);
  LabelledSequence seq;
  seq.id = "episode-" + std::to_string(id);
  const int t_count = length(*rng);
  const int onset = cause == 0 ? t_count : t_count / 2 + length(*rng) % 10;
  seq.x.resize(t_count, kFeatures);
  seq.y.resize(t_count);
  for (int t = 0; t < t_count; ++t) {
    const bool anomalous = t >= onset;
    seq.y[t] = anomalous ? cause : 0;
    for (int j = 0; j < kContinuous; ++j) {
      const double shift = anomalous && j == cause - 1 ? 2.5 : 0.0;
      seq.x(t, j) = static_cast<float>(shift + noise(*rng));
    }
    for (int j = 0; j < kIndicators; ++j) {
      const double p = anomalous && j == cause - 1 ? 0.8 : 0.1;
      seq.x(t, kContinuous + j) = u(*rng) < p ? 1.0f : 0.0f;
    }
    const int favoured = anomalous ? cause - 1 : 0;
    const double draw = u(*rng);
    const int member =
        draw < 0.7 ? favoured : (favoured + (draw < 0.85 ? 1 : 2)) % kOneHot;
    for (int j = 0; j < kOneHot; ++j) {
      seq.x(t, kContinuous + kIndicators + j) = j == member ? 1.0f : 0.0f;
    }
  }
  return seq;
}

// `per_class` episodes of every anomaly class and `safe` safe ones.
TrainingSet MakeSet(int per_class, int safe, uint32_t seed) {
  std::mt19937 rng(seed);
  TrainingSet set;
  set.classes = {"SAFE", "LOC", "DIS", "UNB"};
  set.num_features = kFeatures;
  int id = 0;
  for (int i = 0; i < per_class; ++i) {
    for (int k = 1; k <= 3; ++k)
      set.sequences.push_back(MakeEpisode(k, &rng, id++));
  }
  for (int i = 0; i < safe; ++i)
    set.sequences.push_back(MakeEpisode(0, &rng, id++));
  return set;
}

std::unique_ptr<Engine> TrainAndLoad(const TrainingSet& set,
                                     const TrainOptions& options = {}) {
  absl::StatusOr<TrainResult> trained = Kind().train(set, options);
  EXPECT_TRUE(trained.ok()) << trained.status();
  if (!trained.ok()) return nullptr;
  absl::StatusOr<std::unique_ptr<Engine>> engine = Kind().load(trained->bundle);
  EXPECT_TRUE(engine.ok()) << engine.status();
  return engine.ok() ? *std::move(engine) : nullptr;
}

class HmmEngineTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    train_ = new TrainingSet(MakeSet(8, 4, 1));
    test_ = new TrainingSet(MakeSet(6, 6, 2));
    absl::StatusOr<TrainResult> trained = Kind().train(*train_, {});
    ASSERT_TRUE(trained.ok()) << trained.status();
    bundle_ = new v1::ModelBundle(trained->bundle);
    curve_ = new std::vector<TrainProgress>(trained->curve);
    engine_ = Kind().load(*bundle_)->release();
  }
  static void TearDownTestSuite() {
    delete engine_;
    delete bundle_;
    delete curve_;
    delete test_;
    delete train_;
  }
  static TrainingSet* train_;
  static TrainingSet* test_;
  static v1::ModelBundle* bundle_;
  static std::vector<TrainProgress>* curve_;
  static Engine* engine_;
};
TrainingSet* HmmEngineTest::train_ = nullptr;
TrainingSet* HmmEngineTest::test_ = nullptr;
v1::ModelBundle* HmmEngineTest::bundle_ = nullptr;
std::vector<TrainProgress>* HmmEngineTest::curve_ = nullptr;
Engine* HmmEngineTest::engine_ = nullptr;

TEST_F(HmmEngineTest, BundleDescribesTheEngine) {
  EXPECT_EQ(bundle_->engine(), "hmm");
  ASSERT_EQ(bundle_->classes_size(), 4);
  EXPECT_EQ(bundle_->classes(2), "DIS");
  EXPECT_EQ(engine_->name(), "hmm");
  EXPECT_EQ(engine_->num_features(), kFeatures);
  EXPECT_EQ(engine_->num_classes(), 4);
  // Indicators and the one-hot group are detected from the data.
  const v1::Tensor& kind = bundle_->parameters().at("feature_kind");
  EXPECT_EQ(std::vector<float>(kind.values().begin(), kind.values().end()),
            (std::vector<float>{0, 0, 0, 1, 1, 1, 2, 3, 3}));
  EXPECT_EQ(bundle_->hyperparameters().at("iterations"),
            HmmParams{}.iterations);
  // The default safe model has two states, fitted on the safe episodes.
  EXPECT_EQ(bundle_->parameters().at("safe_transition").shape_size(), 2);
  EXPECT_EQ(bundle_->parameters().at("safe_mean").shape(0), 2);
  EXPECT_GE(bundle_->hyperparameters().at("iterations_run"), 1);
}

TEST_F(HmmEngineTest, ClassifiesEpisodesAndSteps) {
  int right_cases = 0;
  long right_steps = 0, steps = 0;
  for (const LabelledSequence& seq : test_->sequences) {
    absl::StatusOr<Labelling> out = engine_->Label(seq.x);
    ASSERT_TRUE(out.ok()) << out.status();
    ASSERT_EQ(out->labels.size(), seq.y.size());
    const int cause = MajorityVote(seq.y, 4).cause;
    if (MajorityVote(out->labels, 4).cause == cause) ++right_cases;
    for (size_t t = 0; t < seq.y.size(); ++t) {
      right_steps += out->labels[t] == seq.y[t];
      EXPECT_NEAR(out->posteriors.row(t).sum(), 1.0f, 1e-5);
    }
    steps += static_cast<long>(seq.y.size());
  }
  const int cases = static_cast<int>(test_->sequences.size());
  EXPECT_GE(right_cases, cases - 1) << right_cases << " of " << cases;
  EXPECT_GT(static_cast<double>(right_steps) / steps, 0.9);
}

TEST_F(HmmEngineTest, OnlineProbabilitiesAreDistributionsThatFollowTheTrend) {
  for (const LabelledSequence& seq : test_->sequences) {
    std::unique_ptr<EngineState> state = engine_->NewState();
    std::vector<float> probs(4);
    int agree = 0;
    for (int t = 0; t < seq.x.rows(); ++t) {
      state->Step(seq.x.row(t).data(), probs.data());
      float sum = 0;
      for (float p : probs) {
        EXPECT_GE(p, 0.0f);
        EXPECT_LE(p, 1.0f + 1e-6f);
        sum += p;
      }
      EXPECT_NEAR(sum, 1.0f, 1e-5);
      const int argmax = static_cast<int>(
          std::max_element(probs.begin(), probs.end()) - probs.begin());
      agree += argmax == seq.y[t];
    }
    EXPECT_GT(agree, 0.8 * seq.x.rows()) << seq.id;
    // At the last step filtering and smoothing coincide.
    const Labelling whole = *engine_->Label(seq.x);
    for (int k = 0; k < 4; ++k) {
      EXPECT_NEAR(probs[k], whole.posteriors(seq.x.rows() - 1, k), 1e-4);
    }
  }
}

TEST_F(HmmEngineTest, TrainingReportsEveryIteration) {
  ASSERT_FALSE(curve_->empty());
  for (size_t i = 0; i < curve_->size(); ++i) {
    const TrainProgress& p = (*curve_)[i];
    EXPECT_EQ(p.epoch, static_cast<int>(i) + 1);
    EXPECT_EQ(p.epochs, HmmParams{}.iterations);
    EXPECT_GT(p.f1, 0.8);
    // Baum-Welch never raises the loss.
    if (i > 0) {
      EXPECT_LE(p.loss, (*curve_)[i - 1].loss + 1e-9);
    }
  }
  EXPECT_EQ(curve_->back().remaining_seconds, 0);
}

TEST_F(HmmEngineTest, SerialisedBundleGivesIdenticalOutputs) {
  v1::ModelBundle copy;
  ASSERT_TRUE(copy.ParseFromString(bundle_->SerializeAsString()));
  absl::StatusOr<std::unique_ptr<Engine>> loaded = LoadHmmEngine(copy);
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  for (int i = 0; i < 4; ++i) {
    const FeatureMatrix& x = test_->sequences[i].x;
    const Labelling a = *engine_->Label(x);
    const Labelling b = *(*loaded)->Label(x);
    EXPECT_EQ(a.labels, b.labels);
    EXPECT_EQ(a.posteriors, b.posteriors);
    std::unique_ptr<EngineState> sa = engine_->NewState();
    std::unique_ptr<EngineState> sb = (*loaded)->NewState();
    std::vector<float> pa(4), pb(4);
    for (int t = 0; t < x.rows(); ++t) {
      sa->Step(x.row(t).data(), pa.data());
      sb->Step(x.row(t).data(), pb.data());
      ASSERT_EQ(pa, pb) << t;
    }
  }
}

// The message of loading `bundle`, which must fail.
std::string LoadError(const v1::ModelBundle& bundle) {
  absl::StatusOr<std::unique_ptr<Engine>> engine = LoadHmmEngine(bundle);
  EXPECT_FALSE(engine.ok());
  if (engine.ok()) return "";
  EXPECT_EQ(engine.status().code(), absl::StatusCode::kInvalidArgument);
  return std::string(engine.status().message());
}

TEST_F(HmmEngineTest, RefusesInconsistentBundles) {
  v1::ModelBundle wrong_shape = *bundle_;
  (*wrong_shape.mutable_parameters())["transition"].set_shape(0, 4);
  EXPECT_NE(LoadError(wrong_shape).find("\"transition\" has shape [4,2,2]"),
            std::string::npos)
      << LoadError(wrong_shape);

  v1::ModelBundle missing = *bundle_;
  missing.mutable_parameters()->erase("mean");
  EXPECT_NE(LoadError(missing).find("\"mean\" is missing"), std::string::npos);

  v1::ModelBundle extra_class = *bundle_;
  extra_class.add_classes("NEW");
  EXPECT_NE(LoadError(extra_class).find("class_trained"), std::string::npos);

  v1::ModelBundle bad_row = *bundle_;
  (*bad_row.mutable_parameters())["transition"].set_values(0, 0.2f);
  EXPECT_NE(LoadError(bad_row).find("class model LOC: transition row 0"),
            std::string::npos)
      << LoadError(bad_row);

  v1::ModelBundle nan = *bundle_;
  (*nan.mutable_parameters())["variance"].set_values(3, NAN);
  EXPECT_NE(LoadError(nan).find("\"variance\" value 3 is not finite"),
            std::string::npos);

  v1::ModelBundle half_safe = *bundle_;
  half_safe.mutable_parameters()->erase("safe_initial");
  EXPECT_NE(LoadError(half_safe).find("without \"safe_initial\""),
            std::string::npos);

  v1::ModelBundle safe_shape = *bundle_;
  (*safe_shape.mutable_parameters())["safe_mean"].set_shape(1, 5);
  EXPECT_NE(LoadError(safe_shape).find("\"safe_mean\" has shape [2,5]"),
            std::string::npos)
      << LoadError(safe_shape);

  v1::ModelBundle bad_flag = *bundle_;
  (*bad_flag.mutable_parameters())["class_trained"].set_values(1, 0.5f);
  EXPECT_NE(LoadError(bad_flag).find("\"class_trained\" holds 0.5"),
            std::string::npos);

  v1::ModelBundle bad_group = *bundle_;
  (*bad_group.mutable_parameters())["feature_kind"].set_values(0, 3.0f);
  EXPECT_NE(LoadError(bad_group).find("categorical group that never began"),
            std::string::npos)
      << LoadError(bad_group);

  v1::ModelBundle schema = *bundle_;
  schema.mutable_schema()->add_features()->set_name("only");
  EXPECT_NE(LoadError(schema).find("the schema has 1 features"),
            std::string::npos);

  v1::ModelBundle other = *bundle_;
  other.set_engine("crf-arow");
  EXPECT_NE(LoadError(other).find("engine is \"crf-arow\""), std::string::npos);

  const std::string bytes = bundle_->SerializeAsString();
  v1::ModelBundle truncated;
  if (truncated.ParseFromString(bytes.substr(0, bytes.size() / 2))) {
    EXPECT_FALSE(LoadHmmEngine(truncated).ok());
  }
}

TEST_F(HmmEngineTest, LabelsAOneStepHistory) {
  const FeatureMatrix x = test_->sequences[0].x.topRows(1);
  const absl::StatusOr<Labelling> out = engine_->Label(x);
  ASSERT_TRUE(out.ok()) << out.status();
  ASSERT_EQ(out->labels.size(), 1u);
  EXPECT_NEAR(out->posteriors.row(0).sum(), 1.0f, 1e-5);
}

TEST_F(HmmEngineTest, LabelRefusesAHistoryOfTheWrongShape) {
  EXPECT_EQ(engine_->Label(FeatureMatrix(0, kFeatures)).status().code(),
            absl::StatusCode::kInvalidArgument);
  const absl::Status s = engine_->Label(FeatureMatrix::Zero(3, 5)).status();
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("5 features"), std::string::npos) << s;
}

TEST(HmmTrainTest, ParamsAreCheckedAndDocumented) {
  const TrainingSet set = MakeSet(2, 1, 3);
  TrainOptions options;
  options.params = {{"iterationz", "3"}};
  absl::Status s = Kind().train(set, options).status();
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("iterationz"), std::string::npos) << s;
  options.params = {{"iterations", "2.5"}};
  s = Kind().train(set, options).status();
  EXPECT_NE(s.message().find("iterations"), std::string::npos) << s;
  options.params = {{"variance_floor", "-1"}};
  EXPECT_FALSE(Kind().train(set, options).ok());
  bool documented = false;
  for (const std::string& line : Kind().params_help) {
    documented =
        documented ||
        line.rfind(absl::StrCat("iterations (", HmmParams{}.iterations, "): "),
                   0) == 0;
  }
  EXPECT_TRUE(documented);
}

TEST(HmmTrainTest, KindDetectionCanBeTurnedOff) {
  const TrainingSet set = MakeSet(2, 1, 13);
  for (const auto& [params, want] :
       std::vector<std::pair<ParamMap, std::vector<float>>>{
           {{{"categorical_groups", "0"}}, {0, 0, 0, 1, 1, 1, 1, 1, 1}},
           {{{"detect_indicators", "0"}}, std::vector<float>(kFeatures, 0)}}) {
    TrainOptions options;
    options.params = params;
    absl::StatusOr<TrainResult> trained = Kind().train(set, options);
    ASSERT_TRUE(trained.ok()) << trained.status();
    const v1::Tensor& kind = trained->bundle.parameters().at("feature_kind");
    EXPECT_EQ(std::vector<float>(kind.values().begin(), kind.values().end()),
              want);
    EXPECT_TRUE(Kind().load(trained->bundle).ok());
  }
}

TEST(HmmTrainTest, ZeroIterationsKeepsTheLabelledFit) {
  TrainOptions options;
  options.params = {{"iterations", "0"}, {"safe_model", "0"}};
  int calls = 0;
  options.progress = [&](const TrainProgress&) { ++calls; };
  absl::StatusOr<TrainResult> trained = Kind().train(MakeSet(3, 0, 4), options);
  ASSERT_TRUE(trained.ok()) << trained.status();
  EXPECT_EQ(calls, 1);
  EXPECT_EQ(trained->bundle.hyperparameters().at("iterations_run"), 0);
  EXPECT_FALSE(trained->bundle.parameters().contains("safe_initial"));
}

TEST(HmmTrainTest, SafeEpisodesAreLabelledSafe) {
  std::unique_ptr<Engine> engine = TrainAndLoad(MakeSet(6, 6, 5));
  ASSERT_NE(engine, nullptr);
  std::mt19937 rng(6);
  int safe = 0;
  for (int i = 0; i < 10; ++i) {
    const LabelledSequence seq = MakeEpisode(0, &rng, i);
    safe += MajorityVote(engine->Label(seq.x)->labels, 4).cause == kSafeClass;
  }
  EXPECT_GE(safe, 9);
}

// States of the bundle's safe model; 0 if it has none.
int SafeStates(const v1::ModelBundle& bundle) {
  auto it = bundle.parameters().find("safe_initial");
  return it == bundle.parameters().end() ? 0 : it->second.shape(0);
}

TEST(HmmTrainTest, EverySafeModelVariantRoundTrips) {
  const TrainingSet with_safe = MakeSet(3, 3, 12);
  const TrainingSet without_safe = MakeSet(3, 0, 12);
  struct Case {
    const char* safe_model;
    const TrainingSet* data;
    int states;
  };
  for (const Case& c :
       {Case{"0", &with_safe, 0}, Case{"1", &with_safe, 1},
        Case{"2", &with_safe, 2}, Case{"2", &without_safe, 1}}) {
    TrainOptions options;
    options.params = {{"safe_model", c.safe_model}};
    absl::StatusOr<TrainResult> trained = Kind().train(*c.data, options);
    ASSERT_TRUE(trained.ok()) << trained.status();
    EXPECT_EQ(SafeStates(trained->bundle), c.states) << c.safe_model;
    v1::ModelBundle copy;
    ASSERT_TRUE(copy.ParseFromString(trained->bundle.SerializeAsString()));
    absl::StatusOr<std::unique_ptr<Engine>> a = Kind().load(trained->bundle);
    absl::StatusOr<std::unique_ptr<Engine>> b = Kind().load(copy);
    ASSERT_TRUE(a.ok() && b.ok()) << a.status() << b.status();
    for (const LabelledSequence& seq : with_safe.sequences) {
      EXPECT_EQ((*a)->Label(seq.x)->posteriors, (*b)->Label(seq.x)->posteriors);
    }
  }
}

TEST(HmmTrainTest, AClassWithoutEpisodesIsNeverChosen) {
  TrainingSet set = MakeSet(4, 2, 7);
  std::erase_if(set.sequences, [](const LabelledSequence& s) {
    return std::find(s.y.begin(), s.y.end(), 3) != s.y.end();
  });
  std::unique_ptr<Engine> engine = TrainAndLoad(set);
  ASSERT_NE(engine, nullptr);
  std::mt19937 rng(8);
  for (int i = 0; i < 3; ++i) {
    const Labelling out = *engine->Label(MakeEpisode(3, &rng, i).x);
    for (int label : out.labels) EXPECT_NE(label, 3);
    for (int t = 0; t < out.posteriors.rows(); ++t) {
      EXPECT_EQ(out.posteriors(t, 3), 0.0f);
    }
  }
}

TEST(HmmTrainTest, RefusesBadTrainingSets) {
  TrainingSet no_anomaly = MakeSet(0, 3, 9);
  EXPECT_EQ(Kind().train(no_anomaly, {}).status().code(),
            absl::StatusCode::kInvalidArgument);
  TrainingSet bad_label = MakeSet(1, 0, 10);
  bad_label.sequences[1].y[5] = 7;
  const absl::Status s = Kind().train(bad_label, {}).status();
  EXPECT_NE(s.message().find("\"episode-1\" step 5"), std::string::npos) << s;
  TrainingSet nan = MakeSet(1, 0, 11);
  nan.sequences[0].x(2, 1) = NAN;
  EXPECT_NE(Kind().train(nan, {}).status().message().find("feature 1"),
            std::string::npos);
}

}  // namespace
}  // namespace wentwrong::hmm
