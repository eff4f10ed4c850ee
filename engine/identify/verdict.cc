#include "engine/identify/verdict.h"

#include <algorithm>
#include <climits>
#include <cmath>
#include <cstdint>

#include "absl/strings/str_cat.h"

namespace wentwrong {
namespace {

// Mean of posteriors(t, c) over steps [from, rows).
double MeanPosterior(const FeatureMatrix& posteriors, int from, int c) {
  const int rows = static_cast<int>(posteriors.rows());
  if (from >= rows || c >= posteriors.cols()) return 0;
  double sum = 0;
  for (int t = from; t < rows; ++t) sum += posteriors(t, c);
  return sum / (rows - from);
}

struct Tally {
  double weight = 0;
  int64_t earliest_onset = INT64_MAX;  // the safe cause has none
  int first_engine = INT_MAX;
  // The onset of the engine most confident of the cause.
  double best_confidence = -1;
  int confident_onset = -1;
};

double WeightOf(const EngineVerdict& v, const VerdictOptions& options) {
  if (options.rule == ConsensusRule::kMajority) return 1.0;
  auto it = options.weights.find(v.engine);
  return it == options.weights.end() ? 1.0 : it->second;
}

// The consensus of the verdicts `use` accepts (safe, onset -1, when none
// does).
template <typename Use>
EpisodeAnswer Consensus(const std::vector<EngineVerdict>& verdicts,
                        const VerdictOptions& options, Use use) {
  std::map<int, Tally> tallies;
  for (size_t i = 0; i < verdicts.size(); ++i) {
    const EngineVerdict& v = verdicts[i];
    if (!use(v)) continue;
    Tally& t = tallies[v.cause];
    t.weight += WeightOf(v, options);
    if (v.onset_step >= 0) {
      t.earliest_onset = std::min<int64_t>(t.earliest_onset, v.onset_step);
      if (v.confidence > t.best_confidence) {
        t.best_confidence = v.confidence;
        t.confident_onset = v.onset_step;
      }
    }
    t.first_engine = std::min(t.first_engine, static_cast<int>(i));
  }
  const Tally* best_tally = nullptr;
  int best = kSafeClass;
  for (const auto& [cause, t] : tallies) {
    const bool better = best_tally == nullptr ||
                        t.weight > best_tally->weight ||
                        (t.weight == best_tally->weight &&
                         (t.earliest_onset < best_tally->earliest_onset ||
                          (t.earliest_onset == best_tally->earliest_onset &&
                           t.first_engine < best_tally->first_engine)));
    if (better) {
      best = cause;
      best_tally = &t;
    }
  }
  if (best_tally == nullptr) return {kSafeClass, -1};
  return {best, best_tally->confident_onset};
}

}  // namespace

EngineVerdict VerdictOf(const std::string& engine, const Labelling& labelling,
                        int num_classes, const VoteOptions& vote_options) {
  EngineVerdict v;
  v.engine = engine;
  const Vote vote = MajorityVote(labelling.labels, num_classes, vote_options);
  v.votes.assign(num_classes > 0 ? num_classes : 0, 0);
  for (int c = 0; c < num_classes; ++c) {
    if (c < static_cast<int>(vote.votes.size())) v.votes[c] = vote.votes[c];
  }
  v.cause = vote.cause;
  if (vote.cause != kSafeClass && vote.onset_step >= 0) {
    v.onset_step = vote.onset_step;
    v.confidence =
        MeanPosterior(labelling.posteriors, vote.onset_step, vote.cause);
  } else {
    v.confidence = MeanPosterior(labelling.posteriors, 0, kSafeClass);
  }
  return v;
}

EngineVerdict NoVerdict(const std::string& engine, int num_classes) {
  EngineVerdict v;
  v.engine = engine;
  v.votes.assign(num_classes > 0 ? num_classes : 0, 0);
  return v;
}

EpisodeAnswer DecideAnswer(const std::vector<EngineVerdict>& verdicts,
                           std::optional<int> detection_step,
                           bool nominal_detector,
                           const VerdictOptions& options) {
  const EpisodeAnswer consensus =
      Consensus(verdicts, options, [](const EngineVerdict&) { return true; });
  // Only an engine confident of a known anomaly cause may name one that
  // was detected.
  auto confident = [&](const EngineVerdict& v) {
    return v.cause != kSafeClass && v.confidence >= options.unknown_confidence;
  };
  if (!detection_step.has_value()) {
    if (!nominal_detector || !options.require_detection) return consensus;
    if (options.engines_detect) {
      double all = 0, anomalous = 0;
      for (const EngineVerdict& v : verdicts) {
        const double w = WeightOf(v, options);
        all += w;
        if (confident(v)) anomalous += w;
      }
      if (anomalous > all / 2) return Consensus(verdicts, options, confident);
    }
    return {kSafeClass, -1};
  }
  if (std::none_of(verdicts.begin(), verdicts.end(), confident)) {
    return {kUnknownClass, *detection_step};
  }
  if (consensus.cause == kSafeClass) {
    return Consensus(verdicts, options, confident);
  }
  return consensus;
}

std::string CheckVerdictOptions(const VerdictOptions& options) {
  if (!(options.unknown_confidence >= 0 && options.unknown_confidence <= 1)) {
    return absl::StrCat("unknown_confidence ", options.unknown_confidence,
                        " must be in [0, 1] (--unknown-confidence)");
  }
  for (const auto& [engine, weight] : options.weights) {
    if (!(weight >= 0) || !std::isfinite(weight)) {
      return absl::StrCat("the consensus weight of engine ", engine, " is ",
                          weight, "; it must be finite and >= 0");
    }
  }
  return "";
}

}  // namespace wentwrong
