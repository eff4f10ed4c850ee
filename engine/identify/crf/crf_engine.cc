#include "engine/identify/crf/crf_engine.h"

#include <algorithm>
#include <cmath>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "engine/core/status_macros.h"
#include "engine/identify/crf/crf_model.h"

namespace wentwrong::crf {
namespace {

constexpr char kBinCounts[] = "crf.bin_counts";
constexpr char kBinEdges[] = "crf.bin_edges";
constexpr char kState[] = "crf.state";
constexpr char kTransitions[] = "crf.transitions";

class CrfEngine final : public Engine {
 public:
  CrfEngine(std::string name, std::vector<std::string> classes,
            AttributeMap map, std::vector<double> weights)
      : name_(std::move(name)),
        classes_(std::move(classes)),
        map_(std::move(map)),
        shape_{static_cast<int>(classes_.size()), map_.num_attributes()},
        weights_(std::move(weights)),
        exp_trans_(static_cast<size_t>(shape_.num_labels) * shape_.num_labels) {
    trans_max_ =
        ExpTransitions(transitions(), shape_.num_labels, exp_trans_.data());
  }

  const std::string& name() const override { return name_; }
  const std::vector<std::string>& classes() const override { return classes_; }
  int num_features() const override { return map_.num_features(); }
  std::unique_ptr<EngineState> NewState() const override;
  absl::StatusOr<Labelling> Label(const FeatureMatrix& history) const override;

  const AttributeMap& map() const { return map_; }
  const double* weights() const { return weights_.data(); }
  const double* transitions() const {
    return weights_.data() + shape_.trans_offset();
  }

 private:
  const std::string name_;
  const std::vector<std::string> classes_;
  const AttributeMap map_;
  const CrfShape shape_;
  const std::vector<double> weights_;
  std::vector<double> exp_trans_;
  double trans_max_ = 0;
};

// Forward filtering in log space: alpha_t = log P(y_t | x_0..t),
// O(active attributes * L + L^2) per step.
class CrfState final : public EngineState {
 public:
  explicit CrfState(const CrfEngine& engine)
      : engine_(engine),
        attrs_(engine.map().max_active()),
        step_begin_{0, 0},
        score_(engine.num_classes()),
        alpha_(engine.num_classes()),
        next_(engine.num_classes()) {}

  void Step(const float* x, float* probs) override {
    const int L = engine_.num_classes();
    step_begin_[1] = engine_.map().Extract(x, attrs_.data());
    StateScores(engine_.weights(), L, 1, step_begin_, attrs_.data(),
                score_.data());
    FilterStep(engine_.transitions(), score_.data(), L,
               started_ ? alpha_.data() : nullptr, next_.data());
    alpha_.swap(next_);
    started_ = true;
    for (int y = 0; y < L; ++y) {
      probs[y] = static_cast<float>(std::exp(alpha_[y]));
    }
  }

 private:
  const CrfEngine& engine_;
  std::vector<int32_t> attrs_;
  int32_t step_begin_[2];
  std::vector<double> score_;
  std::vector<double> alpha_;  // log P(y_{t-1} | x_0..t-1)
  std::vector<double> next_;
  bool started_ = false;
};

std::unique_ptr<EngineState> CrfEngine::NewState() const {
  return std::make_unique<CrfState>(*this);
}

absl::StatusOr<Labelling> CrfEngine::Label(const FeatureMatrix& history) const {
  if (history.rows() < 1 || history.cols() != num_features()) {
    return absl::InvalidArgumentError(absl::StrCat(
        name_, ": history is ", history.rows(), " x ", history.cols(),
        "; expected at least one row of ", num_features(), " features"));
  }
  const int T = static_cast<int>(history.rows());
  const int L = shape_.num_labels;
  std::vector<int32_t> step_begin(T + 1, 0);
  std::vector<int32_t> attrs(static_cast<size_t>(T) * map_.max_active());
  for (int t = 0; t < T; ++t) {
    step_begin[t + 1] =
        step_begin[t] +
        map_.Extract(history.row(t).data(), attrs.data() + step_begin[t]);
  }
  Workspace ws;
  ws.Resize(T, L);
  StateScores(weights(), L, T, step_begin.data(), attrs.data(),
              ws.score.data());
  std::vector<int32_t> path(T);
  Viterbi(transitions(), T, L, ws, path.data());
  const double log_z = ForwardBackward(exp_trans_.data(), trans_max_, T, L, ws);
  std::vector<double> marginals(static_cast<size_t>(T) * L);
  Marginals(T, L, ws, marginals.data());
  if (!std::isfinite(log_z) ||
      !std::all_of(marginals.begin(), marginals.end(),
                   [](double p) { return std::isfinite(p); })) {
    // Weights so large that exp-space scaling under- or overflows: redo the
    // sequence in log space.
    std::vector<double> scratch(2 * marginals.size());
    LogSpaceMarginals(transitions(), ws.score.data(), T, L, scratch.data(),
                      marginals.data());
  }
  Labelling out;
  out.posteriors =
      Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic,
                                     Eigen::RowMajor>>(marginals.data(), T, L)
          .cast<float>();
  out.labels.assign(path.begin(), path.end());
  return out;
}

v1::Tensor MakeTensor(std::vector<int64_t> shape,
                      const std::vector<double>& values, size_t begin,
                      size_t count) {
  v1::Tensor tensor;
  for (int64_t d : shape) tensor.add_shape(d);
  tensor.mutable_values()->Reserve(static_cast<int>(count));
  for (size_t k = begin; k < begin + count; ++k) {
    tensor.add_values(static_cast<float>(values[k]));
  }
  return tensor;
}

// The tensor `name` of `bundle` with the given rank, its shape product
// matching its value count.
absl::StatusOr<const v1::Tensor*> GetTensor(const v1::ModelBundle& bundle,
                                            const char* name, int rank) {
  auto it = bundle.parameters().find(name);
  if (it == bundle.parameters().end()) {
    return absl::InvalidArgumentError(
        absl::StrCat(bundle.engine(), " bundle has no parameter ", name));
  }
  const v1::Tensor& t = it->second;
  int64_t product = 1;
  for (int64_t d : t.shape()) product *= d;
  if (t.shape_size() != rank || product != t.values_size() ||
      std::any_of(t.shape().begin(), t.shape().end(),
                  [](int64_t d) { return d < 0; })) {
    return absl::InvalidArgumentError(
        absl::StrCat("parameter ", name, " has shape [",
                     absl::StrJoin(t.shape(), ", "), "] and ", t.values_size(),
                     " values; expected a valid rank-", rank, " tensor"));
  }
  return &t;
}

absl::Status CheckShape(const char* name, const v1::Tensor& t, int64_t rows,
                        int64_t cols, const std::string& why) {
  if (t.shape(0) != rows || t.shape(1) != cols) {
    return absl::InvalidArgumentError(absl::StrCat(
        "parameter ", name, " has shape [", t.shape(0), ", ", t.shape(1),
        "]; expected [", rows, ", ", cols, "] (", why, ")"));
  }
  for (float v : t.values()) {
    if (!std::isfinite(v)) {
      return absl::InvalidArgumentError(
          absl::StrCat("parameter ", name, " holds a non-finite weight"));
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<AttributeMap> ReadBins(const v1::ModelBundle& bundle) {
  WW_ASSIGN_OR_RETURN(const v1::Tensor* counts,
                      GetTensor(bundle, kBinCounts, 1));
  WW_ASSIGN_OR_RETURN(const v1::Tensor* edges, GetTensor(bundle, kBinEdges, 1));
  std::vector<int32_t> edge_counts;
  for (float c : counts->values()) {
    if (!(c == std::floor(c)) || c < -1 || c > 1e6) {
      return absl::InvalidArgumentError(absl::StrCat(
          "parameter ", kBinCounts, " holds ", c, "; expected integers >= -1"));
    }
    edge_counts.push_back(static_cast<int32_t>(c));
  }
  return AttributeMap::FromBins(
      std::move(edge_counts),
      std::vector<float>(edges->values().begin(), edges->values().end()));
}

}  // namespace

v1::ModelBundle MakeCrfBundle(const std::string& name,
                              const std::vector<std::string>& classes,
                              const AttributeMap& map,
                              const std::vector<double>& weights) {
  const CrfShape shape{static_cast<int>(classes.size()), map.num_attributes()};
  v1::ModelBundle bundle;
  bundle.set_format("wentwrong.model.v1");
  bundle.set_engine(name);
  for (const std::string& c : classes) bundle.add_classes(c);
  auto& params = *bundle.mutable_parameters();
  const std::vector<double> counts(map.edge_counts().begin(),
                                   map.edge_counts().end());
  const std::vector<double> edges(map.edges().begin(), map.edges().end());
  params[kBinCounts] = MakeTensor({static_cast<int64_t>(counts.size())}, counts,
                                  0, counts.size());
  params[kBinEdges] =
      MakeTensor({static_cast<int64_t>(edges.size())}, edges, 0, edges.size());
  params[kState] = MakeTensor({shape.num_attributes, shape.num_labels}, weights,
                              0, shape.state_size());
  params[kTransitions] =
      MakeTensor({shape.num_labels, shape.num_labels}, weights,
                 shape.trans_offset(), shape.size() - shape.trans_offset());
  return bundle;
}

absl::StatusOr<CrfModel> ReadCrfModel(const v1::ModelBundle& bundle) {
  const int L = bundle.classes_size();
  if (L < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat(bundle.engine(), " bundle has no classes"));
  }
  WW_ASSIGN_OR_RETURN(AttributeMap map, ReadBins(bundle));
  if (bundle.schema().features_size() > 0 &&
      bundle.schema().features_size() != map.num_features()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "schema has ", bundle.schema().features_size(), " features but ",
        kBinCounts, " describes ", map.num_features()));
  }
  WW_ASSIGN_OR_RETURN(const v1::Tensor* state, GetTensor(bundle, kState, 2));
  WW_ASSIGN_OR_RETURN(const v1::Tensor* trans,
                      GetTensor(bundle, kTransitions, 2));
  WW_RETURN_IF_ERROR(
      CheckShape(kState, *state, map.num_attributes(), L,
                 absl::StrCat(map.num_attributes(),
                              " attributes from the bins, ", L, " classes")));
  WW_RETURN_IF_ERROR(
      CheckShape(kTransitions, *trans, L, L, absl::StrCat(L, " classes")));
  std::vector<double> weights(state->values().begin(), state->values().end());
  weights.insert(weights.end(), trans->values().begin(), trans->values().end());
  return CrfModel{std::move(map), std::move(weights)};
}

absl::StatusOr<std::unique_ptr<Engine>> LoadCrfEngine(
    const v1::ModelBundle& bundle) {
  WW_ASSIGN_OR_RETURN(CrfModel model, ReadCrfModel(bundle));
  std::vector<std::string> classes(bundle.classes().begin(),
                                   bundle.classes().end());
  return std::make_unique<CrfEngine>(bundle.engine(), std::move(classes),
                                     std::move(model.map),
                                     std::move(model.weights));
}

}  // namespace wentwrong::crf
