#include "engine/eval/tune.h"

#include <algorithm>

#include <chrono>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "engine/core/status_macros.h"
#include "engine/eval/protocol.h"
#include "engine/train/train.h"

namespace wentwrong::eval {

std::vector<ParamMap> TuneGrid(const std::string& engine) {
  // Each alternative to the defaults, and why it is worth a training:
  if (engine == "lstm") {
    return {{},
            // fewer epochs: 500 overfit small data sets (docs/results.md)
            {{"epochs", "150"}},
            // a smaller layer for data sets of a few dozen episodes
            {{"hidden", "32"}, {"epochs", "150"}},
            // class weights for step classes as imbalanced as SAFE's share
            {{"weighted", "1"}, {"epochs", "150"}}};
  }
  if (engine == "hmm") {
    return {{},
            // the labelled fit: Baum-Welch moves the anomaly state away from
            // the annotation (docs/engines.md, "Choosing iterations")
            {{"iterations", "0"}},
            // a looser floor for features far from unit variance
            {{"variance_floor", "0.01"}}};
  }
  if (engine == "crf-lbfgs") {
    return {{},
            // weaker and stronger L2 regularisation, a decade each way
            {{"c2", "0.1"}},
            {{"c2", "10"}}};
  }
  if (engine == "crf-arow") {
    return {{},
            // AROW's regularisation r a decade each way
            {{"gamma", "0.1"}},
            {{"gamma", "10"}}};
  }
  if (engine == "forest") {
    return {{},
            // shallower trees for few training steps
            {{"max_depth", "6"}},
            // fully grown trees (Breiman's) and class weights
            {{"min_samples", "1"}, {"max_depth", "20"}},
            {{"balanced", "1"}}};
  }
  return {{}};
}

std::vector<ParamMap> FixParams(const std::vector<ParamMap>& grid,
                                const ParamMap& fixed) {
  std::vector<ParamMap> out;
  for (ParamMap point : grid) {
    for (const auto& [key, value] : fixed) point[key] = value;
    if (std::find(out.begin(), out.end(), point) == out.end()) {
      out.push_back(std::move(point));
    }
  }
  if (out.empty()) out.push_back(fixed);
  return out;
}

std::string FormatParams(const ParamMap& params) {
  if (params.empty()) return "defaults";
  return absl::StrJoin(params, ",", absl::PairFormatter("="));
}

absl::StatusOr<std::vector<Split>> InnerSplits(const Dataset& dataset,
                                               const std::vector<int>& train,
                                               int folds, uint64_t seed,
                                               bool stratify) {
  std::vector<std::string> causes;
  for (int i : train) causes.push_back(dataset.episodes[i].info.cause());
  SplitOptions inner;
  inner.splits = folds;
  inner.train_fraction = 1.0 - 1.0 / std::max(2, folds);
  inner.seed = seed;
  inner.stratify = stratify;
  absl::StatusOr<std::vector<Split>> out = MakeSplits(causes, inner);
  if (!out.ok()) return out.status();
  for (Split& fold : *out) {
    for (int& i : fold.train) i = train[i];
    for (int& i : fold.test) i = train[i];
  }
  return out;
}

double StepMacroF(const ConfusionMatrix& m) {
  double sum = 0;
  int present = 0;
  for (const ClassScores& c : ScoreClasses(m)) {
    if (!c.present) continue;
    sum += c.f1;
    ++present;
  }
  return present > 0 ? sum / present : 0;
}

int ChooseGridPoint(const std::vector<GridScore>& scores) {
  int best = -1;
  for (int g = 0; g < static_cast<int>(scores.size()); ++g) {
    const GridScore& s = scores[g];
    if (s.total == 0) continue;
    if (best < 0) {
      best = g;
      continue;
    }
    const GridScore& b = scores[best];
    // right/total > b.right/b.total, compared exactly.
    const int64_t lhs = s.right * b.total;
    const int64_t rhs = b.right * s.total;
    if (lhs > rhs || (lhs == rhs && s.step_f1 > b.step_f1)) best = g;
  }
  return best < 0 ? 0 : best;
}

absl::StatusOr<TuneChoice> TuneEngine(const Dataset& dataset,
                                      const std::vector<int>& train,
                                      const std::string& engine,
                                      const ParamMap& fixed,
                                      const TuneOptions& options) {
  if (options.folds < 2) {
    return absl::InvalidArgumentError(absl::StrCat(
        "tuning needs at least 2 inner folds, not ", options.folds));
  }
  TuneChoice out;
  out.grid = options.search ? FixParams(TuneGrid(engine), fixed)
                            : std::vector<ParamMap>{fixed};
  out.scores.resize(out.grid.size());
  WW_ASSIGN_OR_RETURN(std::vector<Split> folds,
                      InnerSplits(dataset, train, options.folds, options.seed,
                                  options.stratify));
  const auto start = std::chrono::steady_clock::now();
  for (size_t g = 0; g < out.grid.size(); ++g) {
    const double elapsed =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
            .count();
    if (g > 0 && options.budget_seconds > 0 &&
        elapsed > options.budget_seconds) {
      break;
    }
    ConfusionMatrix steps(dataset.info.classes_size());
    for (size_t f = 0; f < folds.size(); ++f) {
      TrainOptions train_options;
      train_options.seed = options.seed;
      train_options.params = out.grid[g];
      auto fail = [&](const absl::Status& s) {
        return absl::Status(
            s.code(), absl::StrCat(engine, " ", FormatParams(out.grid[g]),
                                   ", inner fold ", f + 1, ": ", s.message()));
      };
      absl::StatusOr<TrainResult> trained =
          train::TrainEngine(dataset, folds[f].train, engine, train_options);
      if (!trained.ok()) return fail(trained.status());
      absl::StatusOr<std::unique_ptr<Engine>> model =
          LoadEngine(trained->bundle);
      if (!model.ok()) return fail(model.status());
      absl::StatusOr<std::vector<LabelledSequence>> test =
          train::EncodeEpisodes(trained->bundle, dataset, folds[f].test);
      if (!test.ok()) return fail(test.status());
      absl::StatusOr<SplitOutcome> outcome =
          ScoreOnTest(**model, dataset, folds[f].test, *test, options.vote);
      if (!outcome.ok()) return fail(outcome.status());
      out.scores[g].right += outcome->cases_all.Correct();
      out.scores[g].total += outcome->cases_all.Total();
      WW_RETURN_IF_ERROR(steps.Merge(outcome->steps));
    }
    out.scores[g].step_f1 = StepMacroF(steps);
  }
  out.chosen = ChooseGridPoint(out.scores);
  out.params = out.grid[out.chosen];
  return out;
}

}  // namespace wentwrong::eval
