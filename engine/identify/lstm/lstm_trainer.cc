#include "engine/identify/lstm/lstm_trainer.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <new>
#include <numeric>
#include <random>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "engine/core/status_macros.h"
#include "engine/identify/lstm/lstm_network.h"
#include "engine/identify/lstm/worker_pool.h"

namespace wentwrong::lstm {
namespace {

// Validates every episode of `data`.
absl::Status CheckTrainingSet(const TrainingSet& data) {
  if (data.classes.size() < 2) {
    return absl::InvalidArgumentError("lstm: need at least two classes");
  }
  if (data.num_features < 1) {
    return absl::InvalidArgumentError("lstm: num_features must be >= 1");
  }
  if (data.sequences.empty()) {
    return absl::InvalidArgumentError("lstm: no training episodes");
  }
  const int classes = static_cast<int>(data.classes.size());
  for (const LabelledSequence& seq : data.sequences) {
    const std::string where = absl::StrCat("lstm: episode \"", seq.id, "\"");
    if (seq.x.rows() < 1)
      return absl::InvalidArgumentError(where + " is empty");
    if (seq.x.cols() != data.num_features) {
      return absl::InvalidArgumentError(
          absl::StrCat(where, " has ", seq.x.cols(), " features, expected ",
                       data.num_features));
    }
    if (static_cast<long>(seq.y.size()) != seq.x.rows()) {
      return absl::InvalidArgumentError(
          absl::StrCat(where, " has ", seq.y.size(), " labels for ",
                       seq.x.rows(), " steps"));
    }
    for (size_t t = 0; t < seq.y.size(); ++t) {
      if (seq.y[t] < 0 || seq.y[t] >= classes) {
        return absl::InvalidArgumentError(
            absl::StrCat(where, " step ", t, ": label ", seq.y[t],
                         " not in [0, ", classes, ")"));
      }
    }
    if (!seq.x.allFinite()) {
      return absl::InvalidArgumentError(where + " has a non-finite feature");
    }
  }
  return absl::OkStatus();
}

absl::Status CheckOptions(const LstmTrainOptions& o) {
  auto bad = [](const char* what) {
    return absl::InvalidArgumentError(absl::StrCat("lstm: ", what));
  };
  if (o.hidden < 1) return bad("hidden must be >= 1");
  if (o.epochs < 1) return bad("epochs must be >= 1");
  if (!(o.learning_rate > 0)) return bad("lr must be > 0");
  if (!(o.clip_norm >= 0)) return bad("clip must be >= 0");
  if (o.batch < 1) return bad("batch must be >= 1");
  if (o.lanes < 1) return bad("lanes must be >= 1");
  if (o.threads < 1) return bad("threads must be >= 1");
  return absl::OkStatus();
}

// U(-k, k) for every parameter, k = 1/sqrt(H), in buffer order.
void Initialise(std::mt19937_64& rng, LstmParams<float>* p) {
  const double k = 1.0 / std::sqrt(static_cast<double>(p->shape().hidden));
  for (float& v : p->data()) {
    const double u = static_cast<double>(rng() >> 11) * 0x1.0p-53;
    v = static_cast<float>((2 * u - 1) * k);
  }
}

// Per-class step weights for the cross-entropy (all 1 unless weighted).
std::vector<float> ClassWeights(const TrainingSet& data, bool weighted) {
  const int classes = static_cast<int>(data.classes.size());
  std::vector<float> w(classes, 1.0f);
  if (!weighted) return w;
  std::vector<double> count(classes, 0);
  double total = 0;
  for (const LabelledSequence& seq : data.sequences) {
    for (int y : seq.y) ++count[y];
    total += seq.y.size();
  }
  for (int c = 0; c < classes; ++c) {
    w[c] = count[c] > 0 ? static_cast<float>(total / (classes * count[c])) : 0;
  }
  return w;
}

// One slice of a minibatch: its buffers and what it contributes.
struct SliceResult {
  std::vector<int> members;  // episodes of the slice, longest first
  Workspace<float> ws;
  std::vector<float> row_weight;
  std::vector<int> labels;
  LstmParams<float> grad;
  double loss = 0;  // unweighted Σ -log p over the slice's steps
  std::vector<long> confusion;
};

// The training run: data, options and every buffer, allocated once.
class Trainer {
 public:
  Trainer(const TrainingSet& data, const LstmTrainOptions& o)
      : data_(data),
        o_(o),
        shape_{data.num_features, o.hidden,
               static_cast<int>(data.classes.size())},
        rng_(o.seed),
        params_(shape_),
        grad_(shape_),
        m_(ParamCount(shape_), 0.0f),
        v_(ParamCount(shape_), 0.0f),
        class_weight_(ClassWeights(data, o.class_weighted)),
        pool_(o.threads) {
    Initialise(rng_, &params_);
    if (o.initial != nullptr) params_ = *o.initial;
    int longest = 0;
    for (const LabelledSequence& seq : data.sequences) {
      longest = std::max(longest, static_cast<int>(seq.x.rows()));
    }
    // Every slice has its own buffers, whichever worker runs it.
    slices_.resize((o.batch + o.lanes - 1) / o.lanes);
    for (SliceResult& s : slices_) {
      s.grad = LstmParams<float>(shape_);
      s.ws.Resize(shape_, longest * o.lanes, o.lanes, /*for_backward=*/true);
      s.row_weight.resize(static_cast<size_t>(longest) * o.lanes);
      s.labels.resize(static_cast<size_t>(longest) * o.lanes);
    }
    w_hh_t_.resize(static_cast<size_t>(o.hidden) * 4 * o.hidden);
  }

  std::vector<TrainProgress> Run();
  const LstmParams<float>& params() const { return params_; }

 private:
  void RunMinibatch(const int* members, int count, double* loss,
                    std::vector<long>* confusion);
  void RunSlice(const int* members, int count, float scale, SliceResult* out);
  void Update();
  void TransposeRecurrent();

  const TrainingSet& data_;
  const LstmTrainOptions o_;
  const LstmShape shape_;
  std::mt19937_64 rng_;
  LstmParams<float> params_;
  LstmParams<float> grad_;
  AlignedVector<float> m_, v_;  // Adam moments
  long step_ = 0;               // Adam updates so far
  std::vector<float> class_weight_;
  WorkerPool pool_;
  std::vector<SliceResult> slices_;
  std::vector<int> sorted_;      // the minibatch, longest episode first
  AlignedVector<float> w_hh_t_;  // weight_hh transposed, H x 4H
};

void Trainer::TransposeRecurrent() {
  MapMatrix<float>(w_hh_t_.data(), shape_.hidden, 4 * shape_.hidden) =
      params_.weight_hh().transpose();
}

void Trainer::RunSlice(const int* members, int count, float scale,
                       SliceResult* out) {
  std::vector<int> order(members, members + count);
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) {
    return data_.sequences[a].x.rows() > data_.sequences[b].x.rows();
  });
  std::vector<int> lengths(count);
  for (int b = 0; b < count; ++b) {
    lengths[b] = static_cast<int>(data_.sequences[order[b]].x.rows());
  }
  PackedLayout lay;
  BuildLayout(lengths, &lay);
  Workspace<float>& ws = out->ws;
  float* rw = out->row_weight.data();
  int* labels = out->labels.data();
  const int in = shape_.input;
  for (int t = 0; t < lay.steps(); ++t) {
    for (int b = 0; b < lay.active[t]; ++b) {
      const LabelledSequence& seq = data_.sequences[order[b]];
      const long row = lay.offset[t] + b;
      std::copy_n(seq.x.row(t).data(), in, ws.x.data() + row * in);
      labels[row] = seq.y[t];
      rw[row] = class_weight_[seq.y[t]] * scale;
    }
  }
  Forward(params_, w_hh_t_.data(), lay, &ws);
  std::fill(out->grad.data().begin(), out->grad.data().end(), 0.0f);
  Backward(params_, lay, labels, rw, &ws, &out->grad);
  const int c = shape_.classes;
  out->loss = 0;
  out->confusion.assign(static_cast<size_t>(c) * c, 0);
  for (int r = 0; r < lay.rows(); ++r) {
    const float* pr = ws.probs.data() + static_cast<long>(r) * c;
    out->loss -= std::log(std::max<double>(pr[labels[r]], 1e-30));
    const int pred = static_cast<int>(std::max_element(pr, pr + c) - pr);
    ++out->confusion[static_cast<size_t>(labels[r]) * c + pred];
  }
}

void Trainer::RunMinibatch(const int* members, int count, double* loss,
                           std::vector<long>* confusion) {
  double weight_sum = 0;
  for (int k = 0; k < count; ++k) {
    for (int y : data_.sequences[members[k]].y) weight_sum += class_weight_[y];
  }
  const float scale = weight_sum > 0 ? static_cast<float>(1 / weight_sum) : 0;
  // Deal the episodes, longest first, to the slices in snake order (0, 1,
  // .., S-1, S-1, .., 0, ...), so that the slices' total lengths, and so the
  // workers' loads, are close.
  const int slices = (count + o_.lanes - 1) / o_.lanes;
  std::vector<int>& sorted = sorted_;
  sorted.assign(members, members + count);
  std::stable_sort(sorted.begin(), sorted.end(), [&](int a, int b) {
    return data_.sequences[a].x.rows() > data_.sequences[b].x.rows();
  });
  for (SliceResult& s : slices_) s.members.clear();
  for (int k = 0; k < count; ++k) {
    const int round = k / slices, pos = k % slices;
    const int s = round % 2 == 0 ? pos : slices - 1 - pos;
    slices_[s].members.push_back(sorted[k]);
  }
  pool_.Run(slices, [&](int s, int /*worker*/) {
    RunSlice(slices_[s].members.data(),
             static_cast<int>(slices_[s].members.size()), scale, &slices_[s]);
  });
  AlignedVector<float>& g = grad_.data();
  std::copy(slices_[0].grad.data().begin(), slices_[0].grad.data().end(),
            g.begin());
  for (int s = 0; s < slices; ++s) {
    if (s > 0) {
      const AlignedVector<float>& gs = slices_[s].grad.data();
      for (size_t k = 0; k < g.size(); ++k) g[k] += gs[k];
    }
    *loss += slices_[s].loss;
    for (size_t k = 0; k < confusion->size(); ++k) {
      (*confusion)[k] += slices_[s].confusion[k];
    }
  }
  Update();
}

// Clips grad_ to o_.clip_norm (as torch.nn.utils.clip_grad_norm_) and takes
// one Adam step (Kingma & Ba 2014, with PyTorch's bias correction).
void Trainer::Update() {
  AlignedVector<float>& g = grad_.data();
  if (o_.clip_norm > 0) {
    double sq = 0;
    for (float x : g) sq += static_cast<double>(x) * x;
    const double norm = std::sqrt(sq);
    if (norm > o_.clip_norm) {
      const float f = static_cast<float>(o_.clip_norm / (norm + 1e-6));
      for (float& x : g) x *= f;
    }
  }
  ++step_;
  const float b1 = static_cast<float>(o_.beta1);
  const float b2 = static_cast<float>(o_.beta2);
  const double c1 = 1 - std::pow(o_.beta1, static_cast<double>(step_));
  const double c2 = 1 - std::pow(o_.beta2, static_cast<double>(step_));
  const float step_size = static_cast<float>(o_.learning_rate / c1);
  const float inv_sqrt_c2 = static_cast<float>(1 / std::sqrt(c2));
  const float eps = static_cast<float>(o_.epsilon);
  float* p = params_.data().data();
  const size_t n = g.size();
  for (size_t k = 0; k < n; ++k) {
    m_[k] = b1 * m_[k] + (1 - b1) * g[k];
    v_[k] = b2 * v_[k] + (1 - b2) * g[k] * g[k];
    p[k] -= step_size * m_[k] / (std::sqrt(v_[k]) * inv_sqrt_c2 + eps);
  }
  TransposeRecurrent();
}

std::vector<TrainProgress> Trainer::Run() {
  using Clock = std::chrono::steady_clock;
  const Clock::time_point start = Clock::now();
  std::vector<TrainProgress> curve;
  const int n = static_cast<int>(data_.sequences.size());
  std::vector<int> order(n);
  std::iota(order.begin(), order.end(), 0);
  long total_steps = 0;
  for (const LabelledSequence& seq : data_.sequences)
    total_steps += seq.y.size();
  TransposeRecurrent();
  for (int epoch = 1; epoch <= o_.epochs; ++epoch) {
    for (int i = n - 1; i > 0; --i) {
      std::swap(order[i], order[rng_() % static_cast<uint64_t>(i + 1)]);
    }
    double loss = 0;
    std::vector<long> confusion(
        static_cast<size_t>(shape_.classes) * shape_.classes, 0);
    for (int first = 0; first < n; first += o_.batch) {
      RunMinibatch(order.data() + first, std::min(o_.batch, n - first), &loss,
                   &confusion);
    }
    TrainProgress p;
    p.epoch = epoch;
    p.epochs = o_.epochs;
    p.loss = loss / static_cast<double>(total_steps);
    p.f1 = MacroF1(confusion, shape_.classes);
    p.elapsed_seconds =
        std::chrono::duration<double>(Clock::now() - start).count();
    p.remaining_seconds = p.elapsed_seconds / epoch * (o_.epochs - epoch);
    curve.push_back(p);
    if (o_.progress) o_.progress(p);
  }
  return curve;
}

// Reads `value` of `key` into *out; InvalidArgument naming the key.
template <typename T>
absl::Status ParseValue(const std::string& key, const std::string& value,
                        T* out) {
  bool ok = false;
  if constexpr (std::is_same_v<T, double>) {
    ok = absl::SimpleAtod(value, out) && std::isfinite(*out);
  } else if constexpr (std::is_same_v<T, bool>) {
    ok = absl::SimpleAtob(value, out);
  } else {
    ok = absl::SimpleAtoi(value, out);
  }
  if (ok) return absl::OkStatus();
  return absl::InvalidArgumentError(
      absl::StrCat("lstm: bad value \"", value, "\" for param \"", key, "\""));
}

}  // namespace

std::vector<std::string> LstmParamsHelp() {
  return {
      "hidden (64): hidden units of the LSTM layer",
      "epochs (500): passes over the training episodes",
      "lr (0.001): Adam learning rate",
      "clip (5): clip the gradient's global L2 norm to this; 0 turns it off",
      "batch (4): episodes per Adam update (mean cross-entropy of their steps)",
      "lanes (2): episodes a worker steps in lockstep; a minibatch splits into "
      "ceil(batch/lanes) slices summed in a fixed order, so results do not "
      "depend on the thread count",
      "weighted (0): 1 weighs each class's steps by N/(C*N_c) in the loss",
  };
}

absl::StatusOr<LstmTrainOptions> ParseLstmParams(const TrainOptions& options) {
  LstmTrainOptions o;
  o.seed = options.seed;
  o.threads = options.threads;
  o.progress = options.progress;
  for (const auto& [key, value] : options.params) {
    if (key == "hidden") {
      WW_RETURN_IF_ERROR(ParseValue(key, value, &o.hidden));
    } else if (key == "epochs") {
      WW_RETURN_IF_ERROR(ParseValue(key, value, &o.epochs));
    } else if (key == "lr") {
      WW_RETURN_IF_ERROR(ParseValue(key, value, &o.learning_rate));
    } else if (key == "clip") {
      WW_RETURN_IF_ERROR(ParseValue(key, value, &o.clip_norm));
    } else if (key == "batch") {
      WW_RETURN_IF_ERROR(ParseValue(key, value, &o.batch));
    } else if (key == "lanes") {
      WW_RETURN_IF_ERROR(ParseValue(key, value, &o.lanes));
    } else if (key == "weighted") {
      WW_RETURN_IF_ERROR(ParseValue(key, value, &o.class_weighted));
    } else {
      return absl::InvalidArgumentError(absl::StrCat(
          "lstm: unknown param \"", key,
          "\"; known: hidden, epochs, lr, clip, batch, lanes, weighted"));
    }
  }
  WW_RETURN_IF_ERROR(CheckOptions(o));
  return o;
}

absl::StatusOr<TrainedLstm> TrainLstm(const TrainingSet& data,
                                      const LstmTrainOptions& options) {
  WW_RETURN_IF_ERROR(CheckOptions(options));
  WW_RETURN_IF_ERROR(CheckTrainingSet(data));
  const LstmShape shape{data.num_features, options.hidden,
                        static_cast<int>(data.classes.size())};
  if (options.initial != nullptr && !(options.initial->shape() == shape)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "lstm: initial parameters are for input ",
        options.initial->shape().input, ", hidden ",
        options.initial->shape().hidden, ", classes ",
        options.initial->shape().classes, "; the training set needs input ",
        shape.input, ", hidden ", shape.hidden, ", classes ", shape.classes));
  }
  try {
    Trainer trainer(data, options);
    TrainedLstm out;
    out.curve = trainer.Run();
    out.params = trainer.params();
    return out;
  } catch (const std::bad_alloc&) {
    return absl::ResourceExhaustedError(
        "lstm: out of memory for the training workspaces (longest episode x "
        "lanes rows)");
  }
}

}  // namespace wentwrong::lstm
