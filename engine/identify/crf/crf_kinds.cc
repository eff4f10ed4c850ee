#include "engine/identify/crf/crf_kinds.h"

#include <algorithm>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "engine/core/status_macros.h"
#include "engine/identify/crf/crf_arow_trainer.h"
#include "engine/identify/crf/crf_engine.h"
#include "engine/identify/crf/crf_features.h"
#include "engine/identify/crf/crf_lbfgs_trainer.h"

namespace wentwrong::crf {
namespace {

// One hyper-parameter: its key, where its value goes, and its help line.
struct Param {
  std::string key;
  double* real = nullptr;  // exactly one of real and integer is set
  int* integer = nullptr;
  std::string help;
};

std::string Default(const Param& p) {
  return p.real != nullptr ? absl::StrCat(*p.real) : absl::StrCat(*p.integer);
}

std::vector<std::string> Help(const std::vector<Param>& params) {
  std::vector<std::string> lines;
  for (const Param& p : params) {
    lines.push_back(absl::StrCat(p.key, " (", Default(p), "): ", p.help));
  }
  return lines;
}

// Sets every key of `values` through `params`, recording each final value in
// `hyper`. InvalidArgument naming an unknown key or a value that does not
// parse.
absl::Status Apply(const std::string& engine, const ParamMap& values,
                   const std::vector<Param>& params,
                   std::map<std::string, double>* hyper) {
  for (const auto& [key, text] : values) {
    const Param* found = nullptr;
    for (const Param& p : params) {
      if (p.key == key) found = &p;
    }
    if (found == nullptr) {
      std::vector<std::string> keys;
      for (const Param& p : params) keys.push_back(p.key);
      return absl::InvalidArgumentError(
          absl::StrCat("unknown parameter \"", key, "\" for ", engine,
                       "; known: ", absl::StrJoin(keys, ", ")));
    }
    const bool ok = found->real != nullptr
                        ? absl::SimpleAtod(text, found->real)
                        : absl::SimpleAtoi(text, found->integer);
    if (!ok) {
      return absl::InvalidArgumentError(
          absl::StrCat(engine, " parameter ", key, ": \"", text, "\" is not ",
                       found->real != nullptr ? "a number" : "an integer"));
    }
  }
  for (const Param& p : params) {
    (*hyper)[p.key] = p.real != nullptr ? *p.real : *p.integer;
  }
  return absl::OkStatus();
}

std::vector<Param> LbfgsParams(BinningOptions& bins, LbfgsOptions& o) {
  return {
      {"bins", nullptr, &bins.bins, "quantile bins per continuous feature"},
      {"c2", &o.c2, nullptr, "L2 coefficient: objective + c2 * ||w||^2"},
      {"max_iterations", nullptr, &o.max_iterations, "most L-BFGS iterations"},
      {"epsilon", &o.epsilon, nullptr,
       "stop when ||grad|| < epsilon * max(1, ||w||)"},
      {"past", nullptr, &o.past,
       "iterations over which delta is measured (0: off)"},
      {"delta", &o.delta, nullptr,
       "stop when the objective falls by less than this fraction over past "
       "iterations"},
      {"memories", nullptr, &o.memories, "L-BFGS corrections kept"},
      {"max_linesearch", nullptr, &o.max_linesearch,
       "most evaluations per line search"},
  };
}

std::vector<Param> ArowParams(BinningOptions& bins, ArowOptions& o,
                              int& shuffle, int& inverse) {
  return {
      {"bins", nullptr, &bins.bins, "quantile bins per continuous feature"},
      {"variance", &o.variance, nullptr, "initial variance of every weight"},
      {"gamma", &o.gamma, nullptr,
       "regularisation r of the update (larger: smaller steps)"},
      {"epochs", nullptr, &o.epochs, "passes over the training set"},
      {"shuffle", nullptr, &shuffle,
       "1: visit sequences in a new random order each epoch (seed: --seed)"},
      {"inverse_variance_update", nullptr, &inverse,
       "0: S -= beta S^2 D^2 (Crammer et al.); 1: 1/S += D^2/gamma "
       "(CRFsuite)"},
  };
}

struct Prepared {
  AttributeMap map;
  AttributeSequences data;
};

absl::StatusOr<Prepared> Prepare(const TrainingSet& set,
                                 const BinningOptions& bins) {
  if (set.classes.empty()) {
    return absl::InvalidArgumentError("training set has no classes");
  }
  WW_ASSIGN_OR_RETURN(AttributeMap map,
                      AttributeMap::Fit(set.sequences, set.num_features, bins));
  WW_ASSIGN_OR_RETURN(AttributeSequences data,
                      ExtractSequences(map, set.sequences,
                                       static_cast<int>(set.classes.size())));
  return Prepared{std::move(map), std::move(data)};
}

// The bundle of a trained model with every hyper-parameter's value.
TrainResult MakeResult(const char* engine, const TrainingSet& set,
                       const Prepared& prepared,
                       const std::vector<double>& weights,
                       const std::map<std::string, double>& hyper,
                       std::vector<TrainProgress> curve) {
  TrainResult result;
  result.bundle = MakeCrfBundle(engine, set.classes, prepared.map, weights);
  for (const auto& [key, value] : hyper) {
    (*result.bundle.mutable_hyperparameters())[key] = value;
  }
  result.curve = std::move(curve);
  return result;
}

absl::StatusOr<TrainResult> TrainLbfgsKind(const TrainingSet& set,
                                           const TrainOptions& options) {
  BinningOptions bins;
  LbfgsOptions lbfgs;
  std::map<std::string, double> hyper;
  WW_RETURN_IF_ERROR(
      Apply(kLbfgsEngine, options.params, LbfgsParams(bins, lbfgs), &hyper));
  lbfgs.threads = std::max(1, options.threads);
  WW_ASSIGN_OR_RETURN(Prepared prepared, Prepare(set, bins));
  std::vector<TrainProgress> curve;
  WW_ASSIGN_OR_RETURN(
      std::vector<double> weights,
      TrainLbfgs(prepared.data, lbfgs, options.progress, &curve));
  return MakeResult(kLbfgsEngine, set, prepared, weights, hyper,
                    std::move(curve));
}

absl::StatusOr<TrainResult> TrainArowKind(const TrainingSet& set,
                                          const TrainOptions& options) {
  BinningOptions bins;
  ArowOptions arow;
  int shuffle = 1;
  int inverse = 0;
  std::map<std::string, double> hyper;
  WW_RETURN_IF_ERROR(Apply(kArowEngine, options.params,
                           ArowParams(bins, arow, shuffle, inverse), &hyper));
  arow.shuffle = shuffle != 0;
  arow.inverse_variance_update = inverse != 0;
  arow.seed = options.seed;
  WW_ASSIGN_OR_RETURN(Prepared prepared, Prepare(set, bins));
  std::vector<TrainProgress> curve;
  WW_ASSIGN_OR_RETURN(std::vector<double> weights,
                      TrainArow(prepared.data, arow, options.progress, &curve));
  return MakeResult(kArowEngine, set, prepared, weights, hyper,
                    std::move(curve));
}

}  // namespace

EngineKind LbfgsKind() {
  BinningOptions bins;
  LbfgsOptions lbfgs;
  return {kLbfgsEngine,
          "linear-chain CRF, L2-regularised likelihood minimised with L-BFGS",
          Help(LbfgsParams(bins, lbfgs)), TrainLbfgsKind, LoadCrfEngine};
}

EngineKind ArowKind() {
  BinningOptions bins;
  ArowOptions arow;
  int shuffle = 1;
  int inverse = 0;
  return {kArowEngine,
          "linear-chain CRF trained online with AROW (adaptive "
          "regularisation of weights)",
          Help(ArowParams(bins, arow, shuffle, inverse)), TrainArowKind,
          LoadCrfEngine};
}

}  // namespace wentwrong::crf
