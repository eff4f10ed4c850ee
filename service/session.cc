#include "service/session.h"

#include <algorithm>
#include <chrono>
#include <deque>
#include <limits>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "engine/core/quote.h"
#include "engine/features/layouts.h"
#include "engine/fusion/raw_validate.h"
#include "service/session_identify.h"
#include "service/session_validate.h"

namespace wentwrong::service {
namespace {

using session_internal::ActionHistory;
using session_internal::Refusal;
using session_internal::StreamPosition;

// Times this close are the same time: a plan event stamped with a step's t
// applies to the raw tick of that step, whatever the rounding of either.
constexpr double kSameTime = 1e-6;

// A growing float or double buffer whose capacity doubles up to `limit`
// elements and never beyond: memory stays within the session's bound.
template <typename T>
void Append(std::vector<T>& v, const T* values, size_t n, size_t limit) {
  if (v.size() + n > v.capacity()) {
    v.reserve(std::min(std::max(v.capacity() * 2, n * 64), limit));
  }
  v.insert(v.end(), values, values + n);
}

// Bytes of client strings an action state holds.
uint64_t TextBytes(const v1::ActionState& a) {
  return a.target().size() + a.support().size();
}

absl::Status CheckOptions(const SessionOptions& options) {
  if (const std::string bad = CheckVerdictOptions(options.verdict);
      !bad.empty()) {
    return absl::InvalidArgumentError(bad);
  }
  if (options.max_steps < 1) {
    return absl::InvalidArgumentError("max_steps must be >= 1 (--max-steps)");
  }
  if (options.max_batch_samples < 1) {
    return absl::InvalidArgumentError(
        "max_batch_samples must be >= 1 (--max-batch-samples)");
  }
  if (options.max_id_bytes < 1 || options.max_id_bytes > kMaxIdBytesLimit) {
    return absl::InvalidArgumentError(absl::StrCat(
        "max_id_bytes must be in 1..", kMaxIdBytesLimit, " (--max-id-bytes)"));
  }
  if (options.max_note_bytes < 1 ||
      options.max_note_bytes > kMaxNoteBytesLimit) {
    return absl::InvalidArgumentError(
        absl::StrCat("max_note_bytes must be in 1..", kMaxNoteBytesLimit,
                     " (--max-note-bytes)"));
  }
  if (options.max_episode_objects < 1) {
    return absl::InvalidArgumentError(
        "max_episode_objects must be >= 1 (--max-episode-objects)");
  }
  return fusion::ValidateRawFusionOptions(options.raw);
}

absl::Status CheckStart(const v1::Start& start, const ServingModelSet& models,
                        const SessionOptions& options) {
  if (absl::Status s = CheckStartRequest(start, options); !s.ok()) return s;
  for (int i = 0; i < start.engines_size(); ++i) {
    const std::string& name = start.engines(i);
    if (models.set.Find(name) == nullptr) {
      std::vector<std::string> have;
      for (const auto& e : models.set.engines) have.push_back(e->name());
      return absl::NotFoundError(absl::StrCat(
          "start.engines[", i, "]: model set ", models.set.name, " ",
          models.set.version, " has no engine ", QuoteClient(name), " (it has ",
          absl::StrJoin(have, ", "), ")"));
    }
    for (int j = 0; j < i; ++j) {
      if (start.engines(j) == name) {
        return absl::InvalidArgumentError(
            absl::StrCat("start.engines[", i, "]: engine ", QuoteClient(name),
                         " is named twice"));
      }
    }
  }
  const int engines = start.engines_size() > 0
                          ? start.engines_size()
                          : static_cast<int>(models.set.engines.size());
  const size_t bound = session_internal::IdentificationBound(
      models, engines, start.options().include_labels(), options);
  if (bound > kMaxAnswerBytes) {
    return absl::FailedPreconditionError(absl::StrCat(
        "an identification of this session could take ", bound,
        " bytes, more than the ", kMaxAnswerBytes, " a client accepts: with ",
        engines, " engines and --max-steps ", options.max_steps,
        start.options().include_labels()
            ? ", start.options.include_labels asks for too many labels; "
              "name fewer start.engines or leave include_labels out"
            : "; lower --max-id-bytes or --max-note-bytes"));
  }
  return absl::OkStatus();
}

std::string ActionName(int type) {
  std::string name = v1::ActionType_Name(static_cast<v1::ActionType>(type));
  if (name.rfind("ACTION_TYPE_", 0) == 0) name = name.substr(12);
  std::transform(name.begin(), name.end(), name.begin(),
                 [](unsigned char c) { return std::tolower(c); });
  return name;
}

}  // namespace

absl::Status CheckStartRequest(const v1::Start& start,
                               const SessionOptions& options) {
  if (start.episode_id().empty()) {
    return absl::InvalidArgumentError("start.episode_id is required");
  }
  const std::pair<const std::string*, const char*> names[] = {
      {&start.model_set(), "start.model_set"},
      {&start.options().resume().model_version(),
       "start.options.resume.model_version"}};
  if (auto r = session_internal::CheckLength(
          start.episode_id(), "start.episode_id", kMaxEpisodeIdBytes, "")) {
    return absl::InvalidArgumentError(r->message);
  }
  for (const auto& [value, field] : names) {
    if (auto r = session_internal::CheckLength(*value, field,
                                               kMaxServedNameBytes, "")) {
      return absl::InvalidArgumentError(r->message);
    }
  }
  if (start.engines_size() > kMaxStartEngines) {
    return absl::InvalidArgumentError(
        absl::StrCat("start.engines names ", start.engines_size(),
                     " engines; at most ", kMaxStartEngines, " are allowed"));
  }
  for (int i = 0; i < start.engines_size(); ++i) {
    if (auto r = session_internal::CheckLength(
            start.engines(i), absl::StrCat("start.engines[", i, "]"),
            kMaxServedNameBytes, "")) {
      return absl::InvalidArgumentError(r->message);
    }
  }
  return CheckOptions(options);
}

struct Session::State {
  // The raw fusion checks detection ids against the session's name limit.
  static SessionOptions WithRawIdLimit(SessionOptions o) {
    o.raw.max_id_bytes = o.max_id_bytes;
    return o;
  }

  State(std::shared_ptr<const ServingModelSet> m, const SessionOptions& o,
        SessionObserver* obs)
      : models(std::move(m)),
        options(WithRawIdLimit(o)),
        observer(obs),
        manipulation(models->encoder->schema().encoder() ==
                     features_internal::kManipulationEncoder),
        width(models->encoder->size()),
        encoder(models->encoder->NewState()),
        monitor(o.expectations),
        recorder(models->encoder->schema(), models->set.classes, o.evidence) {}

  const std::shared_ptr<const ServingModelSet> models;
  const SessionOptions options;
  SessionObserver* const observer;
  const std::atomic<bool>* watched = nullptr;  // observer->WatchFlag(info)
  const bool manipulation;  // manipulation/v1, else generic/v1
  const int width;          // features per step
  v1::SessionInfo info;
  v1::StartOptions start;
  std::vector<std::shared_ptr<const Engine>> engines;  // info.engines order
  std::vector<std::string> engine_names;
  std::vector<double> weights;  // consensus weights, info.engines order
  std::vector<std::unique_ptr<EngineState>> engine_states;
  std::unique_ptr<EncoderState> encoder;
  std::unique_ptr<detect::DetectorState> detector;  // null without one
  detect::ExpectationMonitor monitor;
  evidence::EvidenceRecorder recorder;

  StreamPosition position;
  std::vector<float> history;  // steps x width
  std::vector<double> times;   // per step
  ActionHistory actions;
  // The object ids the episode has named (at most max_episode_objects),
  // and the bytes of client strings kept (max_session_text_bytes).
  absl::flat_hash_set<std::string> object_ids;
  uint64_t kept_text = 0;
  v1::ActionState plan_action;  // what the plan says runs now
  bool robot_pending = false;   // the robot flagged an anomaly
  std::string robot_note;
  std::optional<v1::Detection> detection;
  bool ended = false;
  // Session::set_defer_identification; defer_now: for the request being
  // handled (an observation); deferred_seq: the seq of a detection's
  // Identification left for TakeDeferred (0: none).
  bool defer = false;
  bool defer_now = false;
  uint64_t deferred_seq = 0;

  // Raw samples: the fusion (made at the first one), the plan events that
  // wait for the open ticks before them, and what was last reported.
  std::unique_ptr<fusion::RawFusion> raw;
  std::deque<v1::PlanEvent> waiting_plans;
  RawCounts reported;
  uint64_t dropped_ticks = 0;
  std::vector<v1::Observation> ticks;  // reused

  // Per-step buffers, reused.
  std::vector<float> x;
  std::vector<float> probs;
  std::vector<double> seconds;

  void Refuse(uint64_t seq, const Refusal& r,
              std::vector<v1::EpisodeResponse>* out);
  void Observe(uint64_t seq, const v1::Observation& observation,
               std::vector<v1::EpisodeResponse>* out);
  // Steps every engine with x, adding their probabilities to `result`.
  void StepEngines(v1::StepResult* result);
  void Plan(uint64_t seq, const v1::PlanEvent& event,
            std::vector<v1::EpisodeResponse>* out);
  // Applies an accepted plan event to the plan state.
  void ApplyPlan(const v1::PlanEvent& event);
  // Applies the waiting plan events at or before t.
  void ApplyWaitingPlans(double t);
  void Raw(uint64_t seq, const v1::RawSample& sample,
           std::vector<v1::EpisodeResponse>* out);
  // The samples of a RawBatch in order, as Raw would take them one by one.
  void RawBatch(uint64_t seq, const v1::RawBatch& batch,
                std::vector<v1::EpisodeResponse>* out);
  // False (and refused, naming `field`) when this model set takes no raw
  // samples; makes the fusion at the first one.
  bool RawAllowed(uint64_t seq, const char* field,
                  std::vector<v1::EpisodeResponse>* out);
  // Adds one raw sample and steps the ticks it closed; a refusal names the
  // sample's field, prefixed "raw_batch.samples[index]." for index >= 0.
  // True when ticks were stepped.
  bool AddRaw(uint64_t seq, const v1::RawSample& sample, int index,
              std::vector<v1::EpisodeResponse>* out);
  // Steps the fused ticks in `ticks`, answered with `seq`.
  void StepTicks(uint64_t seq, std::vector<v1::EpisodeResponse>* out);
  // Tells the observer what the fusion did since the last report.
  void ReportRaw();
  // The first detection at this step, if any source fires.
  std::optional<v1::Detection> Detect(uint32_t step, double t, int action,
                                      double score,
                                      const v1::Observation& observation,
                                      const v1::ActionState& running);
  void OnFirstDetection(uint64_t seq, const v1::Detection& detection,
                        double score, std::vector<v1::EpisodeResponse>* out);
  v1::Identification Identification(v1::Identification::Trigger trigger);
};

void Session::State::Refuse(uint64_t seq, const Refusal& r,
                            std::vector<v1::EpisodeResponse>* out) {
  v1::EpisodeResponse& response = out->emplace_back();
  response.set_seq(seq);
  v1::RequestError* error = response.mutable_error();
  error->set_code(static_cast<int32_t>(r.code));
  error->set_field(r.field);
  error->set_message(absl::StrCat("seq ", seq, ": ", r.message));
  if (observer != nullptr) observer->OnRefused(static_cast<int>(r.code));
}

void Session::State::Observe(uint64_t seq, const v1::Observation& observation,
                             std::vector<v1::EpisodeResponse>* out) {
  if (auto refusal = session_internal::CheckObservation(
          observation, manipulation, position, options)) {
    Refuse(seq, *refusal, out);
    return;
  }
  const v1::ActionState& running =
      manipulation && observation.manipulation().action().type() !=
                          v1::ACTION_TYPE_UNSPECIFIED
          ? observation.manipulation().action()
          : plan_action;
  const uint64_t action_text =
      actions.WouldRecord(running) ? TextBytes(running) : 0;
  if (manipulation) {
    if (auto refusal = session_internal::CheckNewObjects(
            observation.manipulation(), object_ids, options)) {
      Refuse(seq, *refusal, out);
      return;
    }
    if (auto refusal = session_internal::CheckKeptText(
            kept_text, action_text, "observation.manipulation.action",
            options)) {
      Refuse(seq, *refusal, out);
      return;
    }
  }
  const absl::Status encoded = encoder->Encode(observation, x.data());
  if (!encoded.ok()) {
    Refuse(seq, session_internal::EncoderRefusal(encoded), out);
    return;
  }
  // Accepted: nothing below refuses.
  const uint32_t step = position.steps;
  const double t = observation.t();
  ApplyWaitingPlans(t);
  const size_t limit = static_cast<size_t>(options.max_steps);
  Append(history, x.data(), x.size(), limit * width);
  Append(times, &t, 1, limit);
  ++position.steps;
  position.last_t = t;
  if (manipulation) {
    for (const v1::ObjectBelief& o : observation.manipulation().objects()) {
      object_ids.insert(o.id());
    }
  }
  kept_text += action_text;
  actions.Record(step, running);

  v1::EpisodeResponse& response = out->emplace_back();
  response.set_seq(seq);
  v1::StepResult* result = response.mutable_step();
  result->set_step(step);
  result->set_t(t);
  StepEngines(result);
  const double score =
      detector != nullptr ? detector->Step(x.data(), running.type()) : 0.0;
  result->set_detector_score(score);
  recorder.Observe(step, observation, x.data(), running);
  std::optional<v1::Detection> fired =
      Detect(step, t, running.type(), score, observation, running);
  result->set_detected(detection.has_value() || fired.has_value());
  if (observer != nullptr) observer->OnStep(engine_names, seconds);
  // seq_cst: see EpisodeFeed's step count (a watcher joining now gets
  // this step either in its snapshot or as an event).
  if (watched != nullptr && watched->load(std::memory_order_seq_cst)) {
    observer->OnWatchedStep(info, observation, *result);
  }
  if (fired.has_value()) OnFirstDetection(seq, *fired, score, out);
}

void Session::State::StepEngines(v1::StepResult* result) {
  const int num_classes = static_cast<int>(info.classes_size());
  for (size_t i = 0; i < engine_states.size(); ++i) {
    const auto start_time = std::chrono::steady_clock::now();
    engine_states[i]->Step(x.data(), probs.data());
    seconds[i] = std::chrono::duration<double>(
                     std::chrono::steady_clock::now() - start_time)
                     .count();
    v1::EngineStep* engine_step = result->add_engines();
    engine_step->set_engine(info.engines(static_cast<int>(i)));
    engine_step->mutable_probabilities()->Add(probs.begin(),
                                              probs.begin() + num_classes);
  }
}

std::optional<v1::Detection> Session::State::Detect(
    uint32_t step, double t, int action, double score,
    const v1::Observation& observation, const v1::ActionState& running) {
  // Every source keeps its state current; only the first firing counts.
  std::optional<detect::Violation> violation;
  if (manipulation) {
    violation = monitor.Step(step, observation.manipulation(), t, running);
  }
  const bool robot = robot_pending;
  robot_pending = false;
  if (detection.has_value()) return std::nullopt;
  v1::Detection d;
  d.set_step(step);
  d.set_t(t);
  if (robot) {
    d.set_source(v1::Detection::SOURCE_ROBOT);
    d.set_reason(robot_note.empty() ? "the robot's own detector fired"
                                    : robot_note);
  } else if (violation.has_value()) {
    d.set_source(v1::Detection::SOURCE_EXPECTATION);
    d.set_reason(violation->reason);
  } else if (score > 0) {
    d.set_source(v1::Detection::SOURCE_NOMINAL_MODEL);
    d.set_reason(absl::StrFormat(
        "nominal model score %.2f above its threshold while %s runs", score,
        ActionName(action)));
  } else {
    return std::nullopt;
  }
  return d;
}

void Session::State::OnFirstDetection(uint64_t seq, const v1::Detection& fired,
                                      double score,
                                      std::vector<v1::EpisodeResponse>* out) {
  detection = fired;
  v1::Evidence note;
  note.set_t(fired.t());
  note.set_step(fired.step());
  note.set_text(absl::StrFormat("%s at %.1f s", fired.reason(), fired.t()));
  switch (fired.source()) {
    case v1::Detection::SOURCE_ROBOT:
      note.set_kind(v1::Evidence::KIND_ROBOT);
      note.set_text(
          absl::StrFormat("the robot detected an anomaly at %.1f s: %s",
                          fired.t(), fired.reason()));
      break;
    case v1::Detection::SOURCE_EXPECTATION:
      note.set_kind(v1::Evidence::KIND_EXPECTATION);
      break;
    default:
      note.set_kind(v1::Evidence::KIND_DETECTOR);
      note.set_value(score);
  }
  recorder.Note(note);
  if (observer != nullptr) observer->OnDetection(fired);
  if (start.identify_at_end_only()) return;
  if (defer_now) {
    deferred_seq = seq;
    return;
  }
  v1::EpisodeResponse& response = out->emplace_back();
  response.set_seq(seq);
  *response.mutable_identification() =
      Identification(v1::Identification::TRIGGER_DETECTION);
}

void Session::State::Plan(uint64_t seq, const v1::PlanEvent& event,
                          std::vector<v1::EpisodeResponse>* out) {
  if (auto refusal =
          session_internal::CheckPlanEvent(event, position, options)) {
    Refuse(seq, *refusal, out);
    return;
  }
  // After the oldest open raw tick: it waits for the ticks before it. The
  // queue is bounded by max_plan_events, counted below, and by
  // max_session_text_bytes.
  const bool wait =
      raw != nullptr &&
      (!waiting_plans.empty() || event.t() > raw->open_tick_t() + kSameTime);
  const uint64_t text =
      wait ? TextBytes(event.action()) + event.note().size() : 0;
  if (auto refusal =
          session_internal::CheckKeptText(kept_text, text, "plan", options)) {
    Refuse(seq, *refusal, out);
    return;
  }
  kept_text += text;
  ++position.plan_events;
  position.any_plan = true;
  position.last_plan_t = event.t();
  if (wait) {
    waiting_plans.push_back(event);
    return;
  }
  ApplyPlan(event);
}

void Session::State::ApplyPlan(const v1::PlanEvent& event) {
  switch (event.kind()) {
    case v1::PlanEvent::KIND_ACTION_START:
      plan_action = event.action();
      break;
    case v1::PlanEvent::KIND_ACTION_PHASE:
      plan_action.set_phase(event.action().phase());
      break;
    case v1::PlanEvent::KIND_ACTION_END:
      plan_action.Clear();
      break;
    case v1::PlanEvent::KIND_ANOMALY_DETECTED:
      if (!start.ignore_robot_detection() && !detection.has_value()) {
        robot_pending = true;
        robot_note = event.note();  // at most max_note_bytes
      }
      break;
    default:
      break;
  }
}

void Session::State::ApplyWaitingPlans(double t) {
  while (!waiting_plans.empty() && waiting_plans.front().t() <= t + kSameTime) {
    ApplyPlan(waiting_plans.front());
    waiting_plans.pop_front();
  }
}

bool Session::State::RawAllowed(uint64_t seq, const char* field,
                                std::vector<v1::EpisodeResponse>* out) {
  if (!manipulation) {
    Refuse(seq,
           {absl::StatusCode::kInvalidArgument, field,
            "raw samples need a manipulation/v1 model set; this one's "
            "encoder is generic/v1"},
           out);
    return false;
  }
  if (raw == nullptr) {
    raw = std::make_unique<fusion::RawFusion>(options.raw, models->sound.get());
  }
  return true;
}

bool Session::State::AddRaw(uint64_t seq, const v1::RawSample& sample,
                            int index, std::vector<v1::EpisodeResponse>* out) {
  ticks.clear();
  if (std::optional<fusion::RawRefusal> refusal = raw->Add(sample, &ticks)) {
    if (index < 0) {
      Refuse(seq, {refusal->code, refusal->field, refusal->message}, out);
      return false;
    }
    // RawFusion names fields from the request's "raw"; in a batch the
    // sample is raw_batch.samples[index].
    const std::string prefix = absl::StrCat("raw_batch.samples[", index, "]");
    std::string field = refusal->field;
    if (field == "raw") {
      field = prefix;
    } else if (field.rfind("raw.", 0) == 0) {
      field = absl::StrCat(prefix, field.substr(3));
    } else {
      field = absl::StrCat(prefix, ".", field);
    }
    Refuse(seq,
           {refusal->code, field, absl::StrCat(prefix, ": ", refusal->message)},
           out);
    return false;
  }
  if (ticks.empty()) return false;
  StepTicks(seq, out);
  return true;
}

void Session::State::Raw(uint64_t seq, const v1::RawSample& sample,
                         std::vector<v1::EpisodeResponse>* out) {
  if (!RawAllowed(seq, "raw", out)) return;
  if (AddRaw(seq, sample, -1, out)) ReportRaw();
}

void Session::State::RawBatch(uint64_t seq, const v1::RawBatch& batch,
                              std::vector<v1::EpisodeResponse>* out) {
  const int n = batch.samples_size();
  if (static_cast<uint64_t>(n) > options.max_batch_samples) {
    Refuse(seq,
           {absl::StatusCode::kResourceExhausted, "raw_batch.samples",
            absl::StrCat("the batch holds ", n, " raw samples; at most ",
                         options.max_batch_samples,
                         " are allowed (--max-batch-samples); none was taken")},
           out);
    return;
  }
  if (n == 0 || !RawAllowed(seq, "raw_batch", out)) return;
  bool stepped = false;
  for (int i = 0; i < n; ++i) {
    stepped = AddRaw(seq, batch.samples(i), i, out) || stepped;
  }
  if (stepped) ReportRaw();
}

void Session::State::StepTicks(uint64_t seq,
                               std::vector<v1::EpisodeResponse>* out) {
  for (v1::Observation& tick : ticks) {
    ApplyWaitingPlans(tick.t());
    if (position.steps > 0 && !(tick.t() > position.last_t)) {
      ++dropped_ticks;  // a fused observation already stepped this time
      continue;
    }
    *tick.mutable_manipulation()->mutable_action() = plan_action;
    Observe(seq, tick, out);
  }
  ticks.clear();
}

void Session::State::ReportRaw() {
  if (observer == nullptr || raw == nullptr) return;
  const fusion::RawFusionStats& now = raw->stats();
  RawCounts delta;
  bool any = false;
  auto take = [&any](uint64_t now_value, uint64_t& was, uint64_t& d) {
    d = now_value - was;
    was = now_value;
    any = any || d != 0;
  };
  for (int i = 0; i < fusion::kNumRawSensors; ++i) {
    take(now.accepted[i], reported.fusion.accepted[i],
         delta.fusion.accepted[i]);
    take(now.refused[i], reported.fusion.refused[i], delta.fusion.refused[i]);
    take(now.late[i], reported.fusion.late[i], delta.fusion.late[i]);
    take(now.missing[i], reported.fusion.missing[i], delta.fusion.missing[i]);
  }
  take(now.ticks, reported.fusion.ticks, delta.fusion.ticks);
  take(now.refused_no_kind, reported.fusion.refused_no_kind,
       delta.fusion.refused_no_kind);
  take(dropped_ticks, reported.dropped_ticks, delta.dropped_ticks);
  if (any) observer->OnRawCounts(delta);
}

v1::Identification Session::State::Identification(
    v1::Identification::Trigger trigger) {
  session_internal::HistoryView view;
  view.x = history.data();
  view.steps = position.steps;
  view.width = width;
  view.times = times.data();
  view.actions = &actions;
  session_internal::IdentifyContext context;
  context.engines = &engines;
  context.weights = &weights;
  context.classes = &models->set.classes;
  context.options = &options;
  context.include_labels = start.include_labels();
  context.detection = &detection;
  context.nominal_detector = info.nominal_detector();
  context.recorder = &recorder;
  std::vector<double> label_seconds;
  v1::Identification id =
      session_internal::Identify(trigger, view, context, &label_seconds);
  if (observer != nullptr) {
    observer->OnIdentification(id, label_seconds);
    observer->OnSessionIdentification(info, id);
  }
  return id;
}

absl::StatusOr<std::unique_ptr<Session>> Session::Create(
    const v1::Start& start, std::shared_ptr<const ServingModelSet> models,
    const SessionOptions& options, SessionObserver* observer) {
  if (models == nullptr) {
    return absl::FailedPreconditionError("no model set to serve");
  }
  absl::Status ok = CheckStart(start, *models, options);
  if (!ok.ok()) return ok;
  auto state = std::make_unique<State>(models, options, observer);
  state->start = start.options();
  if (start.engines().empty()) {
    state->engines = models->set.engines;
  } else {
    for (const std::string& name : start.engines()) {
      state->engines.push_back(models->set.Find(name));
    }
  }
  v1::SessionInfo& info = state->info;
  info.set_episode_id(start.episode_id());
  info.set_model_set(models->set.name);
  info.set_model_version(models->set.version);
  for (const std::string& c : models->set.classes) info.add_classes(c);
  for (const auto& engine : state->engines) {
    info.add_engines(engine->name());
    state->engine_names.push_back(engine->name());
    auto w = models->consensus_weights.find(engine->name());
    state->weights.push_back(w != models->consensus_weights.end() ? w->second
                                                                  : 1.0);
    state->engine_states.push_back(engine->NewState());
  }
  info.set_nominal_detector(models->detector != nullptr);
  info.set_max_steps(options.max_steps);
  if (models->detector != nullptr) {
    state->detector = models->detector->NewState();
  }
  state->x.assign(state->width, 0.0f);
  state->probs.assign(models->set.classes.size(), 0.0f);
  state->seconds.assign(state->engines.size(), 0.0);
  if (observer != nullptr) state->watched = observer->WatchFlag(info);
  return std::unique_ptr<Session>(new Session(std::move(state)));
}

Session::Session(std::unique_ptr<State> state) : state_(std::move(state)) {}
Session::~Session() {
  state_->ReportRaw();
  if (state_->observer != nullptr)
    state_->observer->OnSessionClosed(state_->info);
}

const v1::SessionInfo& Session::info() const { return state_->info; }
bool Session::ended() const { return state_->ended; }
void Session::set_defer_identification(bool defer) { state_->defer = defer; }
bool Session::identification_deferred() const {
  return state_->deferred_seq != 0;
}

void Session::TakeDeferred(std::vector<v1::EpisodeResponse>* out) {
  State& s = *state_;
  if (s.deferred_seq == 0) return;
  v1::EpisodeResponse& response = out->emplace_back();
  response.set_seq(s.deferred_seq);
  s.deferred_seq = 0;
  *response.mutable_identification() =
      s.Identification(v1::Identification::TRIGGER_DETECTION);
}
uint32_t Session::steps() const { return state_->position.steps; }

void Session::Handle(const v1::EpisodeRequest& request,
                     std::vector<v1::EpisodeResponse>* out) {
  State& s = *state_;
  const uint64_t seq = request.seq();
  TakeDeferred(out);  // a caller that did not take it gets it first
  s.defer_now =
      s.defer && request.kind_case() == v1::EpisodeRequest::kObservation;
  if (request.kind_case() == v1::EpisodeRequest::KIND_NOT_SET) {
    s.Refuse(seq,
             {absl::StatusCode::kInvalidArgument, "kind",
              "the request has no kind (start, observation, raw, raw_batch, "
              "plan or end)"},
             out);
    return;
  }
  if (s.ended) {
    s.Refuse(seq,
             {absl::StatusCode::kFailedPrecondition, "kind",
              "the episode has ended; nothing may follow End"},
             out);
    return;
  }
  switch (request.kind_case()) {
    case v1::EpisodeRequest::kStart:
      s.Refuse(seq,
               {absl::StatusCode::kFailedPrecondition, "start",
                "the session has already started; Start comes once"},
               out);
      return;
    case v1::EpisodeRequest::kObservation:
      s.Observe(seq, request.observation(), out);
      return;
    case v1::EpisodeRequest::kPlan:
      s.Plan(seq, request.plan(), out);
      return;
    case v1::EpisodeRequest::kRaw:
      s.Raw(seq, request.raw(), out);
      return;
    case v1::EpisodeRequest::kRawBatch:
      s.RawBatch(seq, request.raw_batch(), out);
      return;
    case v1::EpisodeRequest::kEnd: {
      if (s.raw != nullptr) {
        s.ticks.clear();
        s.raw->Flush(&s.ticks);
        s.StepTicks(seq, out);
        s.ReportRaw();
      }
      s.ApplyWaitingPlans(std::numeric_limits<double>::infinity());
      v1::EpisodeResponse& response = out->emplace_back();
      response.set_seq(seq);
      *response.mutable_identification() =
          s.Identification(v1::Identification::TRIGGER_END);
      s.ended = true;
      return;
    }
    default:
      return;
  }
}

}  // namespace wentwrong::service
