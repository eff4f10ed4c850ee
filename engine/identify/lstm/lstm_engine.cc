#include "engine/identify/lstm/lstm_engine.h"

#include <algorithm>
#include <cmath>
#include <new>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "engine/core/status_macros.h"
#include "engine/identify/lstm/lstm_kernels.h"
#include "engine/identify/lstm/lstm_network.h"
#include "engine/identify/lstm/lstm_trainer.h"

namespace wentwrong::lstm {
namespace {

constexpr char kEngineName[] = "lstm";
constexpr char kFormat[] = "wentwrong.model.v1";
// Sizes a bundle may declare; beyond them it is refused as corrupt.
constexpr double kMaxDimension = 1 << 20;

// The tensor shape of a group: [rows, cols] for matrices, [rows] for biases.
std::vector<int64_t> TensorShape(const LstmShape& s, Group g) {
  const std::array<int, 2> d = GroupDims(s, g);
  if (g == Group::kBiasIh || g == Group::kBiasHh || g == Group::kOutBias) {
    return {d[0]};
  }
  return {d[0], d[1]};
}

// Reads a positive integer hyperparameter.
absl::StatusOr<int> ReadDimension(const v1::ModelBundle& bundle,
                                  const std::string& key) {
  const auto it = bundle.hyperparameters().find(key);
  if (it == bundle.hyperparameters().end()) {
    return absl::InvalidArgumentError(
        absl::StrCat("lstm bundle: hyperparameter \"", key, "\" missing"));
  }
  const double v = it->second;
  if (!(v >= 1 && v <= kMaxDimension) || v != std::floor(v)) {
    return absl::InvalidArgumentError(
        absl::StrCat("lstm bundle: hyperparameter \"", key, "\" = ", v,
                     " is not a positive integer size"));
  }
  return static_cast<int>(v);
}

// The per-episode state: h and c of the cell and the step's buffers. It
// reads the engine's parameters, so the engine must outlive it.
class LstmState final : public EngineState {
 public:
  LstmState(const LstmParams<float>& p, const float* w_ih_t,
            const float* w_hh_t, const float* bias)
      : p_(p),
        w_ih_t_(w_ih_t),
        w_hh_t_(w_hh_t),
        bias_(bias),
        h_(p.shape().hidden, 0.0f),
        c_(p.shape().hidden, 0.0f),
        tanh_c_(p.shape().hidden, 0.0f),
        gates_(4 * p.shape().hidden, 0.0f) {}

  void Step(const float* x, float* probs) override {
    const LstmShape& s = p_.shape();
    const int g4 = 4 * s.hidden;
    std::copy_n(bias_, g4, gates_.data());
    GemmAcc(1, s.input, g4, x, w_ih_t_, gates_.data());
    if (started_) GemmAcc(1, s.hidden, g4, h_.data(), w_hh_t_, gates_.data());
    CellForward(1, s.hidden, gates_.data(), started_ ? c_.data() : nullptr,
                c_.data(), tanh_c_.data(), h_.data());
    started_ = true;
    Eigen::Map<Eigen::VectorXf> out(probs, s.classes);
    out.noalias() =
        p_.out_weight() * ConstMapVector<float>(h_.data(), s.hidden);
    out += p_.out_bias();
    SoftmaxRows(1, s.classes, probs);
  }

 private:
  const LstmParams<float>& p_;
  const float* const w_ih_t_;
  const float* const w_hh_t_;
  const float* const bias_;
  AlignedVector<float> h_, c_, tanh_c_, gates_;
  bool started_ = false;
};

class LstmEngine final : public Engine {
 public:
  LstmEngine(LstmParams<float> params, std::vector<std::string> classes)
      : params_(std::move(params)), classes_(std::move(classes)) {
    const LstmShape& s = params_.shape();
    w_ih_t_.resize(static_cast<size_t>(s.input) * 4 * s.hidden);
    MapMatrix<float>(w_ih_t_.data(), s.input, 4 * s.hidden) =
        params_.weight_ih().transpose();
    w_hh_t_.resize(static_cast<size_t>(s.hidden) * 4 * s.hidden);
    MapMatrix<float>(w_hh_t_.data(), s.hidden, 4 * s.hidden) =
        params_.weight_hh().transpose();
    bias_.resize(4 * s.hidden);
    MapVector<float>(bias_.data(), 4 * s.hidden) =
        params_.bias_ih() + params_.bias_hh();
  }

  const std::string& name() const override { return name_; }
  const std::vector<std::string>& classes() const override { return classes_; }
  int num_features() const override { return params_.shape().input; }

  std::unique_ptr<EngineState> NewState() const override {
    return std::make_unique<LstmState>(params_, w_ih_t_.data(), w_hh_t_.data(),
                                       bias_.data());
  }

  absl::StatusOr<Labelling> Label(const FeatureMatrix& history) const override {
    const LstmShape& s = params_.shape();
    if (history.rows() < 1) {
      return absl::InvalidArgumentError("lstm: empty history");
    }
    if (history.cols() != s.input) {
      return absl::InvalidArgumentError(
          absl::StrCat("lstm: history has ", history.cols(),
                       " features, the model expects ", s.input));
    }
    if (!history.allFinite()) {
      return absl::InvalidArgumentError("lstm: history has a non-finite value");
    }
    const int rows = static_cast<int>(history.rows());
    PackedLayout lay;
    BuildLayout({rows}, &lay);
    Workspace<float> ws;
    try {
      ws.Resize(s, rows, 1, /*for_backward=*/false);
    } catch (const std::bad_alloc&) {
      return absl::ResourceExhaustedError(
          absl::StrCat("lstm: out of memory labelling ", rows, " steps"));
    }
    std::copy_n(history.data(), static_cast<long>(rows) * s.input, ws.x.data());
    Forward(params_, w_hh_t_.data(), lay, &ws);
    Labelling out;
    out.posteriors =
        Eigen::Map<const FeatureMatrix>(ws.probs.data(), rows, s.classes);
    out.labels.resize(rows);
    for (int t = 0; t < rows; ++t) {
      out.posteriors.row(t).maxCoeff(&out.labels[t]);
    }
    return out;
  }

 private:
  const std::string name_ = kEngineName;
  const LstmParams<float> params_;
  const std::vector<std::string> classes_;
  AlignedVector<float> w_ih_t_, w_hh_t_, bias_;
};

}  // namespace

void StoreParams(const LstmParams<float>& params, v1::ModelBundle* bundle) {
  const LstmShape& s = params.shape();
  for (int k = 0; k < kNumGroups; ++k) {
    const Group g = static_cast<Group>(k);
    v1::Tensor& t =
        (*bundle->mutable_parameters())[std::string(kGroupNames[k])];
    t.Clear();
    for (int64_t d : TensorShape(s, g)) t.add_shape(d);
    const std::array<int, 2> d = GroupDims(s, g);
    const float* v = params.group(g);
    t.mutable_values()->Add(v, v + static_cast<long>(d[0]) * d[1]);
  }
  auto& hp = *bundle->mutable_hyperparameters();
  hp["input"] = s.input;
  hp["hidden"] = s.hidden;
  hp["classes"] = s.classes;
}

absl::StatusOr<LstmParams<float>> ReadParams(const v1::ModelBundle& bundle) {
  LstmShape s;
  WW_ASSIGN_OR_RETURN(s.input, ReadDimension(bundle, "input"));
  WW_ASSIGN_OR_RETURN(s.hidden, ReadDimension(bundle, "hidden"));
  WW_ASSIGN_OR_RETURN(s.classes, ReadDimension(bundle, "classes"));
  LstmParams<float> params(s);
  for (int k = 0; k < kNumGroups; ++k) {
    const Group g = static_cast<Group>(k);
    const std::string name(kGroupNames[k]);
    const auto it = bundle.parameters().find(name);
    if (it == bundle.parameters().end()) {
      return absl::InvalidArgumentError(
          absl::StrCat("lstm bundle: parameter \"", name, "\" missing"));
    }
    const v1::Tensor& t = it->second;
    const std::vector<int64_t> want = TensorShape(s, g);
    const std::vector<int64_t> got(t.shape().begin(), t.shape().end());
    if (got != want) {
      return absl::InvalidArgumentError(
          absl::StrCat("lstm bundle: parameter \"", name, "\" has shape [",
                       absl::StrJoin(got, ", "), "], expected [",
                       absl::StrJoin(want, ", "), "] for input ", s.input,
                       ", hidden ", s.hidden, ", classes ", s.classes));
    }
    const std::array<int, 2> d = GroupDims(s, g);
    if (t.values_size() != static_cast<long>(d[0]) * d[1]) {
      return absl::InvalidArgumentError(absl::StrCat(
          "lstm bundle: parameter \"", name, "\" has ", t.values_size(),
          " values for shape [", absl::StrJoin(want, ", "), "]"));
    }
    for (int j = 0; j < t.values_size(); ++j) {
      if (!std::isfinite(t.values(j))) {
        return absl::InvalidArgumentError(
            absl::StrCat("lstm bundle: parameter \"", name, "\" value ", j,
                         " is not finite"));
      }
    }
    std::copy(t.values().begin(), t.values().end(), params.group(g));
  }
  return params;
}

absl::StatusOr<std::unique_ptr<Engine>> LoadLstm(
    const v1::ModelBundle& bundle) {
  if (bundle.engine() != kEngineName) {
    return absl::InvalidArgumentError(absl::StrCat(
        "lstm bundle: engine is \"", bundle.engine(), "\", not \"lstm\""));
  }
  WW_ASSIGN_OR_RETURN(LstmParams<float> params, ReadParams(bundle));
  const LstmShape s = params.shape();
  if (bundle.classes_size() != s.classes) {
    return absl::InvalidArgumentError(
        absl::StrCat("lstm bundle: ", bundle.classes_size(),
                     " class names but parameter \"linear.weight\" has ",
                     s.classes, " rows"));
  }
  if (bundle.schema().features_size() > 0 &&
      bundle.schema().features_size() != s.input) {
    return absl::InvalidArgumentError(absl::StrCat(
        "lstm bundle: schema has ", bundle.schema().features_size(),
        " features but parameter \"lstm.weight_ih_l0\" has ", s.input,
        " columns"));
  }
  std::vector<std::string> classes(bundle.classes().begin(),
                                   bundle.classes().end());
  return std::unique_ptr<Engine>(
      new LstmEngine(std::move(params), std::move(classes)));
}

absl::StatusOr<TrainResult> TrainLstmBundle(const TrainingSet& data,
                                            const TrainOptions& options) {
  WW_ASSIGN_OR_RETURN(const LstmTrainOptions o, ParseLstmParams(options));
  WW_ASSIGN_OR_RETURN(TrainedLstm trained, TrainLstm(data, o));
  TrainResult result;
  v1::ModelBundle& b = result.bundle;
  b.set_format(kFormat);
  b.set_engine(kEngineName);
  for (const std::string& c : data.classes) b.add_classes(c);
  StoreParams(trained.params, &b);
  auto& hp = *b.mutable_hyperparameters();
  hp["epochs"] = o.epochs;
  hp["lr"] = o.learning_rate;
  hp["clip"] = o.clip_norm;
  hp["batch"] = o.batch;
  hp["lanes"] = o.lanes;
  hp["weighted"] = o.class_weighted ? 1 : 0;
  hp["seed"] = static_cast<double>(o.seed);
  result.curve = std::move(trained.curve);
  return result;
}

EngineKind Kind() {
  EngineKind kind;
  kind.name = kEngineName;
  kind.description =
      "one LSTM layer, a linear layer and softmax; Adam on the cross-entropy "
      "of every step (Altan & Sariel)";
  kind.params_help = LstmParamsHelp();
  kind.train = TrainLstmBundle;
  kind.load = LoadLstm;
  return kind;
}

}  // namespace wentwrong::lstm
