#include "service/session_identify.h"

#include <algorithm>
#include <chrono>
#include <climits>
#include <cstring>
#include <map>

#include "engine/identify/vote.h"

namespace wentwrong::service::session_internal {
namespace {

bool SameAction(const v1::ActionState& a, const v1::ActionState& b) {
  return a.type() == b.type() && a.phase() == b.phase() &&
         a.target() == b.target() && a.support() == b.support();
}

// Mean of posteriors(t, c) over steps [from, rows).
double MeanPosterior(const FeatureMatrix& posteriors, int from, int c) {
  const int rows = static_cast<int>(posteriors.rows());
  if (from >= rows || c >= posteriors.cols()) return 0;
  double sum = 0;
  for (int t = from; t < rows; ++t) sum += posteriors(t, c);
  return sum / (rows - from);
}

// The verdict of one engine on `history`; the zero-step episode is safe.
v1::EngineVerdict Verdict(const Engine& engine, const FeatureMatrix* x,
                          const HistoryView& history,
                          const IdentifyContext& context) {
  const std::vector<std::string>& classes = *context.classes;
  const int num_classes = static_cast<int>(classes.size());
  v1::EngineVerdict v;
  v.set_engine(engine.name());
  v.set_cause(classes[kSafeClass]);
  absl::StatusOr<Labelling> labelling =
      x != nullptr ? engine.Label(*x)
                   : absl::StatusOr<Labelling>(
                         absl::FailedPreconditionError("no steps"));
  if (!labelling.ok()) {
    // No steps (or an engine that cannot label them): nothing is known to
    // have gone wrong, and nothing supports it.
    for (int c = 0; c < num_classes; ++c) v.add_votes(0);
    return v;
  }
  const Vote vote =
      MajorityVote(labelling->labels, num_classes, context.options->vote);
  for (int c = 0; c < num_classes; ++c) {
    v.add_votes(c < static_cast<int>(vote.votes.size()) ? vote.votes[c] : 0);
  }
  v.set_cause(classes[vote.cause]);
  if (vote.cause != kSafeClass && vote.onset_step >= 0) {
    v.set_onset_step(static_cast<uint32_t>(vote.onset_step));
    v.set_onset_t(history.times[vote.onset_step]);
    *v.mutable_onset_action() = history.actions->At(vote.onset_step);
    v.set_confidence(
        MeanPosterior(labelling->posteriors, vote.onset_step, vote.cause));
  } else {
    v.set_confidence(MeanPosterior(labelling->posteriors, 0, kSafeClass));
  }
  if (context.include_labels) {
    for (int label : labelling->labels) v.add_labels(label);
  }
  return v;
}

struct Tally {
  double weight = 0;  // the consensus weights of the engines voting for it
  int64_t earliest_onset = INT64_MAX;  // the safe cause has none
  int first_engine = INT_MAX;
  // The onset of the engine most confident of the cause: its confidence
  // covers the steps from its onset on, so an onset far off lowers it.
  double best_confidence = -1;
  int confident_onset = -1;
};

// The cause with the largest total consensus weight among `verdicts` (each
// engine's weight from `weights`, all 1 under the plain majority or when
// every weight is 0; engine/identify/consensus.h), with the onset of the
// engine most confident of it (-1: none). Ties: the earliest onset, then
// the engine order. Only verdicts `use` accepts count; the safe class when
// none does.
template <typename Use>
std::pair<std::string, int> Consensus(
    const google::protobuf::RepeatedPtrField<v1::EngineVerdict>& verdicts,
    const std::string& safe, const std::vector<double>* weights, bool weighted,
    Use use) {
  bool any_weight = false;
  for (int i = 0; weights != nullptr && i < verdicts.size() &&
                  i < static_cast<int>(weights->size());
       ++i) {
    any_weight = any_weight || (*weights)[i] > 0;
  }
  auto weight = [&](int i) {
    return weighted && any_weight ? (*weights)[i] : 1.0;
  };
  std::map<std::string, Tally> tallies;
  for (int i = 0; i < verdicts.size(); ++i) {
    const v1::EngineVerdict& v = verdicts[i];
    if (!use(v)) continue;
    Tally& t = tallies[v.cause()];
    t.weight += weight(i);
    if (v.has_onset_step()) {
      t.earliest_onset = std::min<int64_t>(t.earliest_onset, v.onset_step());
    }
    t.first_engine = std::min(t.first_engine, i);
    if (v.has_onset_step() && v.confidence() > t.best_confidence) {
      t.best_confidence = v.confidence();
      t.confident_onset = static_cast<int>(v.onset_step());
    }
  }
  const std::string* best = nullptr;
  const Tally* best_tally = nullptr;
  for (const auto& [cause, t] : tallies) {
    const bool better = best == nullptr || t.weight > best_tally->weight ||
                        (t.weight == best_tally->weight &&
                         (t.earliest_onset < best_tally->earliest_onset ||
                          (t.earliest_onset == best_tally->earliest_onset &&
                           t.first_engine < best_tally->first_engine)));
    if (better) {
      best = &cause;
      best_tally = &t;
    }
  }
  if (best == nullptr) return {safe, -1};
  return {*best, best_tally->confident_onset};
}

// The identification's cause and the onset its evidence is explained at:
// without a detection, safe when a nominal detector watched the session
// and options.require_detection, else the consensus of the verdicts; after
// a detection, that consensus, or that of the engines confident of an
// anomaly cause when it is safe, or UNKNOWN at the detection's step when no
// engine is confident of one.
std::pair<std::string, int> Decide(const v1::Identification& id,
                                   const IdentifyContext& context) {
  const std::string& safe = (*context.classes)[kSafeClass];
  const bool weighted = context.options->consensus.weighted;
  auto consensus = Consensus(id.verdicts(), safe, context.weights, weighted,
                             [](const v1::EngineVerdict&) { return true; });
  const std::optional<v1::Detection>& detection = *context.detection;
  if (!detection.has_value()) {
    if (context.nominal_detector && context.options->require_detection) {
      return {safe, -1};
    }
    return consensus;
  }
  // Something went wrong: only an engine confident of a known anomaly cause
  // may name it.
  const double threshold = context.options->unknown_confidence;
  auto confident = [&](const v1::EngineVerdict& v) {
    return v.cause() != safe && v.confidence() >= threshold;
  };
  bool any = false;
  for (const v1::EngineVerdict& v : id.verdicts()) any = any || confident(v);
  if (!any) return {kUnknownCause, static_cast<int>(detection->step())};
  if (consensus.first == safe) {
    return Consensus(id.verdicts(), safe, context.weights, weighted, confident);
  }
  return consensus;
}

}  // namespace

bool ActionHistory::WouldRecord(const v1::ActionState& action) const {
  return !SameAction(changes_.empty() ? v1::ActionState::default_instance()
                                      : changes_.back().second,
                     action);
}

void ActionHistory::Record(uint32_t step, const v1::ActionState& action) {
  if (!changes_.empty() && SameAction(changes_.back().second, action)) return;
  if (changes_.empty() &&
      SameAction(v1::ActionState::default_instance(), action)) {
    return;
  }
  changes_.emplace_back(step, action);
}

const v1::ActionState& ActionHistory::At(uint32_t step) const {
  // The last change at or before `step`.
  auto it = std::upper_bound(
      changes_.begin(), changes_.end(), step,
      [](uint32_t s, const std::pair<uint32_t, v1::ActionState>& change) {
        return s < change.first;
      });
  if (it == changes_.begin()) return v1::ActionState::default_instance();
  return std::prev(it)->second;
}

namespace {

// Bytes of a varint of `v`.
size_t VarintBytes(uint64_t v) {
  size_t n = 1;
  while (v >= 128) {
    v >>= 7;
    ++n;
  }
  return n;
}

// A length-delimited field of `n` bytes: tag, length, bytes.
size_t Delimited(size_t n) { return 2 + VarintBytes(n) + n; }

size_t Longest(const std::vector<std::string>& names) {
  size_t n = 0;
  for (const std::string& s : names) n = std::max(n, s.size());
  return n;
}

// The text an evidence item or a detection reason may hold beyond the
// names in it: its words and up to four numbers printed with one decimal
// (a finite double may print as 310 digits).
constexpr size_t kTextFixedBytes = 2048;
// Names a text holds at most (an expectation's "a: rests on b, not on c").
constexpr size_t kNamesPerText = 3;
// Fixed-width fields of a message (numbers, enums, booleans), generously.
constexpr size_t kScalarBytes = 64;

}  // namespace

size_t IdentificationBound(const ServingModelSet& models, int engines,
                           bool include_labels, const SessionOptions& options) {
  const std::vector<std::string>& classes = models.set.classes;
  std::vector<std::string> names;
  for (const auto& engine : models.set.engines) names.push_back(engine->name());
  const size_t engine_name = Longest(names);
  names.clear();
  for (const auto& f : models.encoder->schema().features()) {
    names.push_back(f.name());
  }
  const size_t name = std::max<size_t>(options.max_id_bytes, Longest(names));
  const size_t cause = std::max(Longest(classes), sizeof(kUnknownCause));
  const size_t num_classes = std::max<size_t>(classes.size(), 1);
  const size_t text = kTextFixedBytes + kNamesPerText * name +
                      std::max<size_t>(options.max_note_bytes, name);
  const size_t action = Delimited(kScalarBytes + 2 * Delimited(name));
  size_t verdict = kScalarBytes + Delimited(engine_name) + Delimited(cause) +
                   Delimited(num_classes * VarintBytes(UINT32_MAX)) + action;
  if (include_labels) {
    verdict += Delimited(static_cast<size_t>(options.max_steps) *
                         VarintBytes(num_classes - 1));
  }
  const size_t evidence =
      Delimited(kScalarBytes + Delimited(name) + Delimited(text));
  const size_t detection = Delimited(kScalarBytes + Delimited(text));
  const size_t id =
      kScalarBytes + Delimited(cause) + detection +
      static_cast<size_t>(std::max(engines, 0)) * Delimited(verdict) +
      options.evidence.max_items * evidence;
  return kScalarBytes + Delimited(id);  // the EpisodeResponse around it
}

v1::Identification Identify(v1::Identification::Trigger trigger,
                            const HistoryView& history,
                            const IdentifyContext& context,
                            std::vector<double>* seconds) {
  v1::Identification id;
  id.set_trigger(trigger);
  id.set_steps(history.steps);
  id.set_t(history.steps > 0 ? history.times[history.steps - 1] : 0.0);
  // One copy of the history for every engine's whole-history inference.
  FeatureMatrix x;
  if (history.steps > 0) {
    x.resize(history.steps, history.width);
    std::memcpy(x.data(), history.x,
                sizeof(float) * history.steps * history.width);
  }
  seconds->assign(context.engines->size(), 0.0);
  for (size_t i = 0; i < context.engines->size(); ++i) {
    const auto start = std::chrono::steady_clock::now();
    *id.add_verdicts() =
        Verdict(*(*context.engines)[i], history.steps > 0 ? &x : nullptr,
                history, context);
    (*seconds)[i] =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
            .count();
  }
  auto [cause, onset] = Decide(id, context);
  if (cause == kUnknownCause) id.set_unknown(true);
  if (context.detection->has_value()) {
    *id.mutable_detection() = **context.detection;
  }
  id.set_cause(cause);
  for (v1::Evidence& e : context.recorder->Explain(cause, onset)) {
    *id.add_evidence() = std::move(e);
  }
  return id;
}

}  // namespace wentwrong::service::session_internal
