#include "engine/identify/crf/crf_arow_trainer.h"

#include <algorithm>
#include <chrono>
#include <numeric>

#include "absl/strings/str_cat.h"
#include "engine/identify/crf/crf_engine.h"
#include "engine/identify/crf/crf_objective.h"

namespace wentwrong::crf {

ArowTrainer::ArowTrainer(const AttributeSequences& data,
                         const ArowOptions& options)
    : data_(data),
      options_(options),
      shape_{data.num_labels, data.num_attributes},
      w_(shape_.size(), 0.0),
      variance_(shape_.size(), options.variance),
      delta_(shape_.size(), 0.0),
      marked_(shape_.size(), 0),
      order_(data.num_sequences()),
      viterbi_(std::max(1, data.max_length)),
      rng_(options.seed) {
  touched_.reserve(shape_.size());
  std::iota(order_.begin(), order_.end(), 0);
  ws_.Resize(std::max(1, data.max_length), shape_.num_labels);
  epoch_.confusion.assign(
      static_cast<size_t>(shape_.num_labels) * shape_.num_labels, 0);
}

ArowTrainer::ArowTrainer(const AttributeSequences& data,
                         const ArowOptions& options,
                         std::vector<double> weights)
    : ArowTrainer(data, options) {
  if (weights.size() == w_.size()) w_ = std::move(weights);
}

void ArowTrainer::Add(size_t k, double v) {
  if (!marked_[k]) {
    marked_[k] = 1;
    touched_.push_back(static_cast<int32_t>(k));
  }
  delta_[k] += v;
}

const ArowEpoch& ArowTrainer::Epoch() {
  if (options_.shuffle) std::shuffle(order_.begin(), order_.end(), rng_);
  const int L = shape_.num_labels;
  epoch_.steps = epoch_.errors = epoch_.updates = 0;
  std::fill(epoch_.confusion.begin(), epoch_.confusion.end(), 0);
  for (int s : order_) {
    const int first = data_.seq_begin[s];
    const int T = data_.seq_begin[s + 1] - first;
    StateScores(w_.data(), L, T, data_.step_begin.data() + first,
                data_.attrs.data(), ws_.score.data());
    Viterbi(w_.data() + shape_.trans_offset(), T, L, ws_, viterbi_.data());
    int64_t hamming = 0;
    for (int t = 0; t < T; ++t) {
      const int gold = data_.labels[first + t];
      hamming += gold != viterbi_[t];
      ++epoch_.confusion[gold * L + viterbi_[t]];
    }
    epoch_.steps += T;
    epoch_.errors += hamming;
    if (hamming > 0) Update(s, hamming);
  }
  return epoch_;
}

void ArowTrainer::Update(int s, int64_t hamming) {
  const int L = shape_.num_labels;
  const int first = data_.seq_begin[s];
  const int T = data_.seq_begin[s + 1] - first;
  const int32_t* gold = data_.labels.data() + first;
  const size_t trans = shape_.trans_offset();
  for (int t = 0; t < T; ++t) {
    const int g = gold[t];
    const int z = viterbi_[t];
    if (g != z) {
      for (int32_t k = data_.step_begin[first + t];
           k < data_.step_begin[first + t + 1]; ++k) {
        const size_t row = static_cast<size_t>(data_.attrs[k]) * L;
        Add(row + g, 1.0);
        Add(row + z, -1.0);
      }
    }
    if (t > 0) {
      Add(trans + gold[t - 1] * L + g, 1.0);
      Add(trans + viterbi_[t - 1] * L + z, -1.0);
    }
  }
  double margin = 0.0;
  double v = 0.0;
  for (int32_t k : touched_) {
    margin += w_[k] * delta_[k];
    v += variance_[k] * delta_[k] * delta_[k];
  }
  const double beta = 1.0 / (v + options_.gamma);
  const double alpha = std::max(0.0, hamming - margin) * beta;
  if (alpha > 0.0) {
    ++epoch_.updates;
    for (int32_t k : touched_) {
      const double d = delta_[k];
      w_[k] += alpha * variance_[k] * d;
      if (options_.inverse_variance_update) {
        variance_[k] = 1.0 / (1.0 / variance_[k] + d * d / options_.gamma);
      } else {
        variance_[k] -= beta * variance_[k] * variance_[k] * d * d;
      }
    }
  }
  for (int32_t k : touched_) {
    delta_[k] = 0.0;
    marked_[k] = 0;
  }
  touched_.clear();
}

absl::StatusOr<std::vector<double>> TrainArow(
    const AttributeSequences& data, const ArowOptions& options,
    const ProgressFn& progress, std::vector<TrainProgress>* curve) {
  if (!(options.variance > 0) || !(options.gamma > 0) || options.epochs < 1) {
    return absl::InvalidArgumentError(
        "AROW options out of range: need variance > 0, gamma > 0, "
        "epochs >= 1");
  }
  if (data.num_steps() == 0) {
    return absl::InvalidArgumentError("no training steps");
  }
  ArowTrainer trainer(data, options);
  const auto start = std::chrono::steady_clock::now();
  for (int e = 1; e <= options.epochs; ++e) {
    const ArowEpoch& epoch = trainer.Epoch();
    TrainProgress p;
    p.epoch = e;
    p.epochs = options.epochs;
    p.loss =
        static_cast<double>(epoch.errors) / std::max<int64_t>(1, epoch.steps);
    p.f1 = MacroF1(epoch.confusion, data.num_labels);
    p.elapsed_seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
            .count();
    p.remaining_seconds = p.elapsed_seconds / e * (options.epochs - e);
    if (curve != nullptr) curve->push_back(p);
    if (progress) progress(p);
  }
  return trainer.weights();
}

absl::StatusOr<v1::ModelBundle> AdaptArowBundle(
    const v1::ModelBundle& bundle, const LabelledSequence& sequence,
    const ArowOptions& options, int max_passes, int* passes,
    int64_t* remaining) {
  if (!(options.variance > 0) || !(options.gamma > 0) || max_passes < 1) {
    return absl::InvalidArgumentError(
        "online adaptation: variance and gamma must be > 0, passes >= 1");
  }
  absl::StatusOr<CrfModel> model = ReadCrfModel(bundle);
  if (!model.ok()) return model.status();
  absl::StatusOr<AttributeSequences> data =
      ExtractSequences(model->map, {sequence}, bundle.classes_size());
  if (!data.ok()) return data.status();
  ArowOptions once = options;
  once.shuffle = false;
  ArowTrainer trainer(*data, once, std::move(model->weights));
  *passes = 0;
  *remaining = 0;
  while (*passes < max_passes) {
    ++*passes;
    *remaining = trainer.Epoch().errors;
    if (*remaining == 0) break;
  }
  v1::ModelBundle adapted =
      MakeCrfBundle(bundle.engine(),
                    std::vector<std::string>(bundle.classes().begin(),
                                             bundle.classes().end()),
                    model->map, trainer.weights());
  v1::ModelBundle out = bundle;
  *out.mutable_parameters() = adapted.parameters();
  return out;
}

}  // namespace wentwrong::crf
