#include "service/session_identify.h"

#include <algorithm>
#include <chrono>
#include <cstring>

#include "engine/identify/verdict.h"

namespace wentwrong::service::session_internal {
namespace {

bool SameAction(const v1::ActionState& a, const v1::ActionState& b) {
  return a.type() == b.type() && a.phase() == b.phase() &&
         a.target() == b.target() && a.support() == b.support();
}

// The verdict of one engine on `history` (`x` null: no steps), and its
// message.
EngineVerdict Verdict(const Engine& engine, const FeatureMatrix* x,
                      const HistoryView& history,
                      const IdentifyContext& context, v1::EngineVerdict* out) {
  const std::vector<std::string>& classes = *context.classes;
  const int num_classes = static_cast<int>(classes.size());
  absl::StatusOr<Labelling> labelling =
      x != nullptr ? engine.Label(*x)
                   : absl::StatusOr<Labelling>(
                         absl::FailedPreconditionError("no steps"));
  // No steps (or an engine that cannot label them): nothing is known to have
  // gone wrong, and nothing supports it.
  const EngineVerdict v =
      labelling.ok() ? VerdictOf(engine.name(), *labelling, num_classes,
                                 context.options->verdict.vote)
                     : NoVerdict(engine.name(), num_classes);
  out->set_engine(engine.name());
  out->set_cause(classes[v.cause]);
  for (int votes : v.votes) out->add_votes(votes);
  if (v.onset_step >= 0) {
    out->set_onset_step(static_cast<uint32_t>(v.onset_step));
    out->set_onset_t(history.times[v.onset_step]);
    *out->mutable_onset_action() = history.actions->At(v.onset_step);
  }
  out->set_confidence(v.confidence);
  if (context.include_labels && labelling.ok()) {
    for (int label : labelling->labels) out->add_labels(label);
  }
  return v;
}

// The verdict options of the session's answer: with
// options.weighted_consensus and a model set that carries consensus
// weights (wentwrong train --tune), each engine's verdict counts its
// weight; else every verdict counts 1 (as when every weight is 0).
VerdictOptions AnswerOptions(const IdentifyContext& context) {
  VerdictOptions options = context.options->verdict;
  if (!context.options->weighted_consensus || context.weights == nullptr) {
    return options;
  }
  bool any = false;
  for (double w : *context.weights) any = any || w > 0;
  if (!any) return options;
  options.rule = ConsensusRule::kWeighted;
  for (size_t i = 0; i < context.engines->size() && i < context.weights->size();
       ++i) {
    options.weights[(*context.engines)[i]->name()] = (*context.weights)[i];
  }
  return options;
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
  std::vector<EngineVerdict> verdicts;
  for (size_t i = 0; i < context.engines->size(); ++i) {
    const auto start = std::chrono::steady_clock::now();
    verdicts.push_back(Verdict(*(*context.engines)[i],
                               history.steps > 0 ? &x : nullptr, history,
                               context, id.add_verdicts()));
    (*seconds)[i] =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
            .count();
  }
  const std::optional<v1::Detection>& detection = *context.detection;
  std::optional<int> detection_step;
  if (detection.has_value()) {
    detection_step = static_cast<int>(detection->step());
    *id.mutable_detection() = *detection;
  }
  const EpisodeAnswer answer =
      DecideAnswer(verdicts, detection_step, context.nominal_detector,
                   AnswerOptions(context));
  const std::string cause = answer.cause == kUnknownClass
                                ? std::string(kUnknownCause)
                                : (*context.classes)[answer.cause];
  if (answer.cause == kUnknownClass) id.set_unknown(true);
  const int onset = answer.onset_step;
  id.set_cause(cause);
  for (v1::Evidence& e : context.recorder->Explain(cause, onset)) {
    *id.add_evidence() = std::move(e);
  }
  return id;
}

}  // namespace wentwrong::service::session_internal
