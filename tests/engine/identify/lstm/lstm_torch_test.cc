// The forward pass against PyTorch's nn.LSTM + nn.Linear + softmax on fixed
// weights. The fixtures come from scripts/make_lstm_fixtures.py (see its
// header for how to rerun it).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "engine/identify/lstm/lstm_engine.h"
#include "engine/identify/lstm/lstm_network.h"
#include "engine/identify/lstm/lstm_trainer.h"
#include "google/protobuf/struct.pb.h"
#include "google/protobuf/util/json_util.h"

namespace wentwrong::lstm {
namespace {

namespace pb = google::protobuf;

std::string FixturePath() {
  const char* root = std::getenv("WENTWRONG_SOURCE_DIR");
  return std::string(root != nullptr ? root : ".") +
         "/tests/engine/identify/lstm/fixtures/torch_reference.json";
}

// A list of lists of numbers as a matrix.
FeatureMatrix ToMatrix(const pb::Value& v) {
  const pb::ListValue& rows = v.list_value();
  const int cols =
      rows.values_size() > 0 ? rows.values(0).list_value().values_size() : 0;
  FeatureMatrix m(rows.values_size(), cols);
  for (int r = 0; r < rows.values_size(); ++r) {
    const pb::ListValue& row = rows.values(r).list_value();
    for (int c = 0; c < cols; ++c) {
      m(r, c) = static_cast<float>(row.values(c).number_value());
    }
  }
  return m;
}

struct Case {
  std::string name;
  v1::ModelBundle bundle;
  FeatureMatrix x, hidden_states, probs;
  Labels labels;
  // A few Adam steps from the bundle's weights on `labels`.
  double lr = 0, clip = 0;
  int updates = 0;
  std::vector<double> losses;  // before each update
  v1::ModelBundle trained;     // the parameters after them
};

std::vector<Case> LoadCases() {
  std::ifstream in(FixturePath());
  std::stringstream text;
  text << in.rdbuf();
  pb::Struct doc;
  const auto status = pb::util::JsonStringToMessage(text.str(), &doc);
  EXPECT_TRUE(status.ok()) << FixturePath() << ": " << status.ToString();
  std::vector<Case> cases;
  for (const pb::Value& v : doc.fields().at("cases").list_value().values()) {
    const auto& f = v.struct_value().fields();
    Case c;
    c.name = f.at("name").string_value();
    std::string bundle_json;
    EXPECT_TRUE(
        pb::util::MessageToJsonString(f.at("bundle"), &bundle_json).ok());
    EXPECT_TRUE(pb::util::JsonStringToMessage(bundle_json, &c.bundle).ok());
    c.x = ToMatrix(f.at("x"));
    c.hidden_states = ToMatrix(f.at("hidden_states"));
    c.probs = ToMatrix(f.at("probs"));
    for (const pb::Value& y : f.at("labels").list_value().values()) {
      c.labels.push_back(static_cast<int>(y.number_value()));
    }
    const auto& train = f.at("train").struct_value().fields();
    c.lr = train.at("lr").number_value();
    c.clip = train.at("clip").number_value();
    c.updates = static_cast<int>(train.at("updates").number_value());
    for (const pb::Value& l : train.at("losses").list_value().values()) {
      c.losses.push_back(l.number_value());
    }
    c.trained = c.bundle;
    std::string params_json;
    EXPECT_TRUE(
        pb::util::MessageToJsonString(train.at("parameters"), &params_json)
            .ok());
    v1::ModelBundle params;
    EXPECT_TRUE(pb::util::JsonStringToMessage(
                    "{\"parameters\":" + params_json + "}", &params)
                    .ok());
    *c.trained.mutable_parameters() = params.parameters();
    cases.push_back(std::move(c));
  }
  return cases;
}

constexpr float kTolerance = 2e-6f;

TEST(LstmTorchTest, FixturesAreThere) {
  const std::vector<Case> cases = LoadCases();
  ASSERT_EQ(cases.size(), 2u);
  for (const Case& c : cases) {
    EXPECT_GT(c.x.rows(), 1) << c.name;
    EXPECT_EQ(c.probs.rows(), c.x.rows()) << c.name;
  }
}

TEST(LstmTorchTest, HiddenStatesMatchNnLstm) {
  for (const Case& c : LoadCases()) {
    absl::StatusOr<LstmParams<float>> p = ReadParams(c.bundle);
    ASSERT_TRUE(p.ok()) << p.status();
    const LstmShape& s = p->shape();
    std::vector<float> w_hh_t(static_cast<size_t>(s.hidden) * 4 * s.hidden);
    MapMatrix<float>(w_hh_t.data(), s.hidden, 4 * s.hidden) =
        p->weight_hh().transpose();
    const int rows = static_cast<int>(c.x.rows());
    PackedLayout layout;
    BuildLayout({rows}, &layout);
    Workspace<float> ws;
    ws.Resize(s, rows, 1, /*for_backward=*/false);
    std::copy_n(c.x.data(), c.x.size(), ws.x.data());
    Forward(*p, w_hh_t.data(), layout, &ws);
    const FeatureMatrix hidden =
        Eigen::Map<const FeatureMatrix>(ws.hidden.data(), rows, s.hidden);
    EXPECT_LT((hidden - c.hidden_states).cwiseAbs().maxCoeff(), kTolerance)
        << c.name;
  }
}

TEST(LstmTorchTest, LabelAndStepMatchTorchProbabilities) {
  for (const Case& c : LoadCases()) {
    absl::StatusOr<std::unique_ptr<Engine>> engine = LoadLstm(c.bundle);
    ASSERT_TRUE(engine.ok()) << engine.status();
    absl::StatusOr<Labelling> labelling = (*engine)->Label(c.x);
    ASSERT_TRUE(labelling.ok()) << labelling.status();
    EXPECT_LT((labelling->posteriors - c.probs).cwiseAbs().maxCoeff(),
              kTolerance)
        << c.name;
    std::unique_ptr<EngineState> state = (*engine)->NewState();
    std::vector<float> probs((*engine)->num_classes());
    for (int t = 0; t < c.x.rows(); ++t) {
      state->Step(c.x.row(t).data(), probs.data());
      for (int k = 0; k < (*engine)->num_classes(); ++k) {
        EXPECT_NEAR(probs[k], c.probs(t, k), kTolerance)
            << c.name << " step " << t << " class " << k;
      }
    }
  }
}

TEST(LstmTorchTest, TrainingStepsMatchTorchAdamWithClipping) {
  for (const Case& c : LoadCases()) {
    absl::StatusOr<LstmParams<float>> initial = ReadParams(c.bundle);
    absl::StatusOr<LstmParams<float>> want = ReadParams(c.trained);
    ASSERT_TRUE(initial.ok() && want.ok()) << c.name;
    TrainingSet data;
    data.classes.assign(c.bundle.classes().begin(), c.bundle.classes().end());
    data.num_features = static_cast<int>(c.x.cols());
    data.sequences.push_back({c.name, c.x, c.labels});
    LstmTrainOptions o;
    o.hidden = initial->shape().hidden;
    o.epochs = c.updates;  // one sequence: one update per epoch
    o.learning_rate = c.lr;
    o.clip_norm = c.clip;
    o.batch = 1;
    o.lanes = 1;
    o.threads = 1;
    o.initial = &*initial;
    absl::StatusOr<TrainedLstm> trained = TrainLstm(data, o);
    ASSERT_TRUE(trained.ok()) << trained.status();
    ASSERT_EQ(trained->curve.size(), c.losses.size());
    for (size_t k = 0; k < c.losses.size(); ++k) {
      EXPECT_NEAR(trained->curve[k].loss, c.losses[k], 1e-5)
          << c.name << " update " << k;
    }
    const AlignedVector<float>& got = trained->params.data();
    float worst = 0;
    for (size_t k = 0; k < got.size(); ++k) {
      worst = std::max(worst, std::abs(got[k] - want->data()[k]));
    }
    // One Adam step moves a weight by about lr * m / (sqrt(v) + eps); for
    // a weight whose gradient is near eps (1e-8), float rounding that
    // differs between CPUs (FMA under -march=native) changes that ratio
    // visibly. 5e-5 is a thousandth of one step at the fixtures' lr (0.05);
    // 1.1e-5 was seen on an AVX2 machine, under 1e-5 on others.
    EXPECT_LT(worst, 5e-5) << c.name;
  }
}

TEST(LstmTorchTest, InitialParametersOfAnotherShapeAreRefused) {
  const std::vector<Case> cases = LoadCases();
  ASSERT_FALSE(cases.empty());
  absl::StatusOr<LstmParams<float>> initial = ReadParams(cases[0].bundle);
  ASSERT_TRUE(initial.ok());
  TrainingSet data;
  data.classes = {"a", "b", "c"};
  data.num_features = static_cast<int>(cases[0].x.cols());
  data.sequences.push_back({"one", cases[0].x, cases[0].labels});
  LstmTrainOptions o;
  o.hidden = initial->shape().hidden + 1;
  o.epochs = 1;
  o.initial = &*initial;
  absl::StatusOr<TrainedLstm> trained = TrainLstm(data, o);
  ASSERT_FALSE(trained.ok());
  EXPECT_NE(trained.status().message().find("initial"), std::string::npos);
}

}  // namespace
}  // namespace wentwrong::lstm
