// The forward pass against PyTorch's nn.LSTM + nn.Linear + softmax on fixed
// weights. The fixtures come from scripts/make_lstm_fixtures.py (see its
// header for how to rerun it).
#include <gtest/gtest.h>

#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "engine/identify/lstm/lstm_engine.h"
#include "engine/identify/lstm/lstm_network.h"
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
    ws.Resize(s, rows, 1);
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

}  // namespace
}  // namespace wentwrong::lstm
