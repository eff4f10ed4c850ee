#include "engine/identify/hmm/hmm_train.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <optional>
#include <utility>

#include "absl/strings/str_cat.h"
#include "engine/core/status_macros.h"
#include "engine/identify/hmm/hmm_params.h"
#include "engine/identify/hmm/hmm_set.h"

namespace wentwrong::hmm {
namespace {

absl::Status ValidateSequence(const LabelledSequence& seq, int num_features,
                              int num_classes) {
  const std::string name = absl::StrCat("training sequence \"", seq.id, "\"");
  if (seq.x.rows() < 1) {
    return absl::InvalidArgumentError(absl::StrCat(name, " has no steps"));
  }
  if (seq.x.cols() != num_features) {
    return absl::InvalidArgumentError(absl::StrCat(
        name, " has ", seq.x.cols(), " features, want ", num_features));
  }
  if (static_cast<long>(seq.y.size()) != seq.x.rows()) {
    return absl::InvalidArgumentError(absl::StrCat(
        name, " has ", seq.y.size(), " labels for ", seq.x.rows(), " steps"));
  }
  for (int t = 0; t < seq.x.rows(); ++t) {
    if (seq.y[t] < 0 || seq.y[t] >= num_classes) {
      return absl::InvalidArgumentError(absl::StrCat(
          name, " step ", t, ": label ", seq.y[t], " is not a class index"));
    }
    for (int j = 0; j < num_features; ++j) {
      if (!std::isfinite(seq.x(t, j))) {
        return absl::InvalidArgumentError(
            absl::StrCat(name, " step ", t, " feature ", j, " is not finite"));
      }
    }
  }
  return absl::OkStatus();
}

absl::Status ValidateTrainingSet(const TrainingSet& data) {
  if (data.classes.size() < 2) {
    return absl::InvalidArgumentError(
        "the training set needs a safe class and at least one anomaly class");
  }
  if (data.num_features < 1) {
    return absl::InvalidArgumentError("the training set has no features");
  }
  if (data.sequences.empty()) {
    return absl::InvalidArgumentError("the training set has no sequences");
  }
  for (const LabelledSequence& seq : data.sequences) {
    WW_RETURN_IF_ERROR(ValidateSequence(seq, data.num_features,
                                        static_cast<int>(data.classes.size())));
  }
  return absl::OkStatus();
}

// The anomaly class with most steps (ties: the lower index), or kSafeClass.
int CauseOf(const Labels& y, int num_classes) {
  std::vector<int> count(num_classes, 0);
  for (int label : y) ++count[label];
  int cause = kSafeClass;
  for (int k = 1; k < num_classes; ++k) {
    if (count[k] > 0 && (cause == kSafeClass || count[k] > count[cause])) {
      cause = k;
    }
  }
  return cause;
}

// The sequences and state labels one model is fitted on.
struct ModelData {
  int num_states = 2;
  std::vector<const FeatureMatrix*> x;
  std::vector<Labels> states;
  long steps = 0;
};

// Macro F-score over the classes that occur in `gold` or `pred`.
double MacroF1(const std::vector<Labels>& gold, const std::vector<Labels>& pred,
               int num_classes) {
  std::vector<double> tp(num_classes, 0), fp(num_classes, 0),
      fn(num_classes, 0);
  for (size_t i = 0; i < gold.size(); ++i) {
    for (size_t t = 0; t < gold[i].size(); ++t) {
      const int g = gold[i][t];
      const int p = pred[i][t];
      if (g == p) {
        ++tp[g];
      } else {
        ++fp[p];
        ++fn[g];
      }
    }
  }
  double sum = 0;
  int n = 0;
  for (int k = 0; k < num_classes; ++k) {
    if (tp[k] + fp[k] + fn[k] == 0) continue;
    sum += 2 * tp[k] / (2 * tp[k] + fp[k] + fn[k]);
    ++n;
  }
  return n == 0 ? 0 : sum / n;
}

// Splits the training set into the data of each model (index 0: the safe
// model; k: class k). safe_model 1 (or 2 without safe episodes): one state
// over every SAFE step. 2: two states over the safe episodes, the first half
// of each episode initialising state 0 and the second half state 1.
std::vector<ModelData> SplitByModel(const TrainingSet& data, int safe_model) {
  const int c = static_cast<int>(data.classes.size());
  std::vector<ModelData> out(c);
  std::vector<int> causes;
  for (const LabelledSequence& seq : data.sequences) {
    causes.push_back(CauseOf(seq.y, c));
  }
  const bool two_state =
      safe_model == 2 && std::count(causes.begin(), causes.end(), 0) > 0;
  out[0].num_states = two_state ? 2 : 1;
  for (size_t i = 0; i < data.sequences.size(); ++i) {
    const LabelledSequence& seq = data.sequences[i];
    const int t_count = static_cast<int>(seq.y.size());
    Labels safe_states(t_count), class_states(t_count);
    for (int t = 0; t < t_count; ++t) {
      safe_states[t] = two_state                ? (2 * t < t_count ? 0 : 1)
                       : seq.y[t] == kSafeClass ? 0
                                                : -1;
      class_states[t] = seq.y[t] == kSafeClass ? 0 : 1;
    }
    const int cause = causes[i];
    ModelData* targets[2] = {
        !two_state || cause == kSafeClass ? &out[0] : nullptr,
        cause == kSafeClass ? nullptr : &out[cause]};
    Labels* labels[2] = {&safe_states, &class_states};
    for (int k = 0; k < 2; ++k) {
      if (targets[k] == nullptr) continue;
      targets[k]->x.push_back(&seq.x);
      targets[k]->states.push_back(std::move(*labels[k]));
      targets[k]->steps += seq.x.rows();
    }
  }
  return out;
}

// Runs the E-step of `model` over `data`.
SufficientStats EStep(const HmmModel& model, const ModelData& data) {
  SufficientStats stats = model.EmptyStats();
  for (const FeatureMatrix* x : data.x) model.Accumulate(*x, &stats);
  return stats;
}

// The end of the smallest run of two or more Bernoulli columns starting at
// `begin` in which exactly one column is 1 at every training step; -1 if
// there is none.
int OneHotEnd(const TrainingSet& data, const std::vector<EmissionKind>& kinds,
              int begin) {
  std::vector<std::vector<int>> sums;  // per sequence, per step
  for (const LabelledSequence& seq : data.sequences) {
    sums.emplace_back(seq.x.rows(), 0);
  }
  for (int end = begin; end < data.num_features; ++end) {
    if (kinds[end] != EmissionKind::kBernoulli) return -1;
    bool all_one = true;
    for (size_t i = 0; i < data.sequences.size(); ++i) {
      const FeatureMatrix& x = data.sequences[i].x;
      for (int t = 0; t < x.rows(); ++t) {
        sums[i][t] += x(t, end) == 1.0f ? 1 : 0;
        if (sums[i][t] > 1) return -1;
        all_one = all_one && sums[i][t] == 1;
      }
    }
    if (all_one) return end > begin ? end + 1 : -1;
  }
  return -1;
}

}  // namespace

std::vector<EmissionKind> DetectKinds(const TrainingSet& data,
                                      bool detect_indicators,
                                      bool detect_groups) {
  std::vector<EmissionKind> kinds(data.num_features, EmissionKind::kGaussian);
  if (!detect_indicators) return kinds;
  for (int j = 0; j < data.num_features; ++j) {
    bool binary = true;
    for (const LabelledSequence& seq : data.sequences) {
      for (int t = 0; binary && t < seq.x.rows(); ++t) {
        binary = seq.x(t, j) == 0.0f || seq.x(t, j) == 1.0f;
      }
      if (!binary) break;
    }
    if (binary) kinds[j] = EmissionKind::kBernoulli;
  }
  if (!detect_groups) return kinds;
  for (int j = 0; j < data.num_features; ++j) {
    const int end = OneHotEnd(data, kinds, j);
    if (end < 0) continue;
    kinds[j] = EmissionKind::kCategoricalFirst;
    for (int k = j + 1; k < end; ++k) kinds[k] = EmissionKind::kCategoricalNext;
    j = end - 1;
  }
  return kinds;
}

namespace {

using Clock = std::chrono::steady_clock;

// The models being trained, their data and their current E-step.
struct TrainState {
  std::vector<EmissionKind> kinds;
  std::vector<ModelData> data;
  std::vector<std::optional<HmmModel>> models;
  std::vector<SufficientStats> stats;  // E-step of the current models
  std::vector<bool> converged;
};

absl::StatusOr<TrainState> InitialFit(const TrainingSet& data,
                                      const HmmParams& params) {
  TrainState st;
  st.kinds =
      DetectKinds(data, params.detect_indicators, params.categorical_groups);
  st.data = SplitByModel(data, params.safe_model);
  const int c = static_cast<int>(data.classes.size());
  st.models.resize(c);
  st.stats.resize(c);
  st.converged.assign(c, true);
  bool any_class = false;
  for (int m = 0; m < c; ++m) {
    if (m == 0 && params.safe_model == 0) continue;
    if (st.data[m].x.empty()) continue;
    std::vector<const Labels*> states;
    for (const Labels& s : st.data[m].states) states.push_back(&s);
    WW_ASSIGN_OR_RETURN(HmmModel model, HmmModel::FitFromLabels(
                                            st.data[m].num_states, st.kinds,
                                            st.data[m].x, states, params.fit));
    st.models[m] = std::move(model);
    any_class = any_class || m > 0;
    if (st.data[m].num_states < 2) continue;  // nothing to re-estimate
    st.stats[m] = EStep(*st.models[m], st.data[m]);
    st.converged[m] = false;
  }
  if (!any_class) {
    return absl::InvalidArgumentError(
        "no training sequence has an anomaly label; the HMM engine needs at "
        "least one anomalous episode");
  }
  return st;
}

// One Baum-Welch iteration of every model that has not converged.
absl::Status Iterate(const HmmParams& params, TrainState* st) {
  for (size_t m = 0; m < st->models.size(); ++m) {
    if (st->converged[m]) continue;
    const double before = st->stats[m].log_likelihood;
    WW_ASSIGN_OR_RETURN(HmmModel next,
                        st->models[m]->Maximize(st->stats[m], params.fit));
    st->models[m] = std::move(next);
    st->stats[m] = EStep(*st->models[m], st->data[m]);
    const double gain =
        (st->stats[m].log_likelihood - before) / st->data[m].steps;
    if (gain < params.tolerance) st->converged[m] = true;
  }
  return absl::OkStatus();
}

// The training curve's point for the current models.
absl::StatusOr<TrainProgress> Measure(const TrainingSet& data,
                                      const TrainState& st, int epoch,
                                      int epochs, bool last,
                                      Clock::time_point start) {
  double log_lik = 0;
  long steps = 0;
  for (size_t m = 0; m < st.models.size(); ++m) {
    if (!st.models[m].has_value() || st.data[m].num_states < 2) continue;
    log_lik += st.stats[m].log_likelihood;
    steps += st.data[m].steps;
  }
  WW_ASSIGN_OR_RETURN(HmmSet set, HmmSet::Create(st.kinds, st.models));
  std::vector<Labels> gold, pred;
  for (const LabelledSequence& seq : data.sequences) {
    gold.push_back(seq.y);
    pred.push_back(set.Label(seq.x).labels);
  }
  TrainProgress p;
  p.epoch = epoch;
  p.epochs = epochs;
  p.loss = -log_lik / static_cast<double>(steps);
  p.f1 = MacroF1(gold, pred, static_cast<int>(data.classes.size()));
  p.elapsed_seconds =
      std::chrono::duration<double>(Clock::now() - start).count();
  p.remaining_seconds = last ? 0 : p.elapsed_seconds / epoch * (epochs - epoch);
  return p;
}

}  // namespace

absl::StatusOr<TrainResult> TrainHmm(const TrainingSet& data,
                                     const TrainOptions& options) {
  const Clock::time_point start = Clock::now();
  WW_ASSIGN_OR_RETURN(const HmmParams params, ParseHmmParams(options.params));
  WW_RETURN_IF_ERROR(ValidateTrainingSet(data));
  WW_ASSIGN_OR_RETURN(TrainState st, InitialFit(data, params));
  TrainResult result;
  // With no Baum-Welch iterations the labelled fit is the one point.
  const int epochs = std::max(params.iterations, 1);
  int run = 0;
  for (int epoch = 1; epoch <= epochs; ++epoch) {
    if (params.iterations > 0) {
      WW_RETURN_IF_ERROR(Iterate(params, &st));
      run = epoch;
    }
    bool done = epoch == epochs;
    if (!done) {
      done = true;
      for (bool c : st.converged) done = done && c;
    }
    WW_ASSIGN_OR_RETURN(TrainProgress p,
                        Measure(data, st, epoch, epochs, done, start));
    result.curve.push_back(p);
    if (options.progress) options.progress(p);
    if (done) break;
  }
  WW_ASSIGN_OR_RETURN(HmmSet set, HmmSet::Create(st.kinds, st.models));
  v1::ModelBundle& bundle = result.bundle;
  bundle.set_engine("hmm");
  for (const std::string& c : data.classes) bundle.add_classes(c);
  WriteHmmSet(set, &bundle);
  RecordHmmParams(params, &bundle);
  (*bundle.mutable_hyperparameters())["iterations_run"] = run;
  return result;
}

}  // namespace wentwrong::hmm
