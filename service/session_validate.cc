#include "service/session_validate.h"

#include <cmath>

#include "absl/strings/str_cat.h"
#include "engine/core/quote.h"
#include "engine/data/dataset.h"

namespace wentwrong::service::session_internal {
namespace {

Refusal Invalid(std::string field, std::string message) {
  return Refusal{absl::StatusCode::kInvalidArgument, std::move(field),
                 std::move(message)};
}

// "observation.manipulation.gripper_force is nan; it must be finite".
std::optional<Refusal> Finite(double v, const std::string& field) {
  if (std::isfinite(v)) return std::nullopt;
  return Invalid(field, absl::StrCat(field, " is ", v, "; it must be finite"));
}

std::optional<Refusal> CheckVec3(const v1::Vec3& v, const std::string& field) {
  if (auto r = Finite(v.x(), field + ".x")) return r;
  if (auto r = Finite(v.y(), field + ".y")) return r;
  return Finite(v.z(), field + ".z");
}

// A name (object id, type, action target, ...) of at most max_id_bytes;
// `field` is made only when it fails.
template <typename Field>
std::optional<Refusal> CheckId(const std::string& value, Field field,
                               const SessionOptions& options) {
  if (value.size() <= options.max_id_bytes) return std::nullopt;
  return CheckLength(value, field(), options.max_id_bytes, "--max-id-bytes");
}

std::optional<Refusal> CheckAction(const v1::ActionState& a,
                                   const std::string& prefix,
                                   const SessionOptions& options) {
  if (auto r = CheckId(
          a.target(), [&] { return prefix + ".target"; }, options)) {
    return r;
  }
  return CheckId(
      a.support(), [&] { return prefix + ".support"; }, options);
}

std::optional<Refusal> CheckManipulation(const v1::ManipulationObservation& m,
                                         const SessionOptions& options) {
  const std::string p = "observation.manipulation.";
  if (auto r = CheckAction(m.action(), p + "action", options)) return r;
  for (int i = 0; i < m.objects_size(); ++i) {
    const v1::ObjectBelief& o = m.objects(i);
    const auto field = [&](const char* name) {
      return
          [&p, i, name] { return absl::StrCat(p, "objects[", i, "].", name); };
    };
    if (auto r = CheckId(o.id(), field("id"), options)) return r;
    if (auto r = CheckId(o.type(), field("type"), options)) return r;
    if (auto r = CheckId(o.on(), field("on"), options)) return r;
  }
  // Field names are built only for a value that fails.
  if (!std::isfinite(m.laser_distance_m())) {
    return Finite(m.laser_distance_m(), p + "laser_distance_m");
  }
  if (!std::isfinite(m.finger_position())) {
    return Finite(m.finger_position(), p + "finger_position");
  }
  if (!std::isfinite(m.gripper_force())) {
    return Finite(m.gripper_force(), p + "gripper_force");
  }
  for (int i = 0; i < m.objects_size(); ++i) {
    const v1::ObjectBelief& o = m.objects(i);
    if (std::isfinite(o.position().x()) && std::isfinite(o.position().y()) &&
        std::isfinite(o.position().z()) && std::isfinite(o.offset().x()) &&
        std::isfinite(o.offset().y()) && std::isfinite(o.offset().z())) {
      continue;
    }
    const std::string object = absl::StrCat(p, "objects[", i, "]");
    if (auto r = CheckVec3(o.position(), object + ".position")) return r;
    if (auto r = CheckVec3(o.offset(), object + ".offset")) return r;
  }
  if (m.objects_size() > static_cast<int64_t>(options.max_objects)) {
    return Invalid(
        p + "objects",
        absl::StrCat(p, "objects has ", m.objects_size(), " objects; at most ",
                     options.max_objects, " are allowed (--max-objects)"));
  }
  return std::nullopt;
}

// A generic value's name or category: the field is the map's, since the
// name itself is what is wrong.
std::optional<Refusal> CheckGenericName(const std::string& name,
                                        const char* field, const char* what,
                                        const SessionOptions& options) {
  if (name.size() <= options.max_id_bytes) return std::nullopt;
  return Invalid(field, absl::StrCat(field, " has a ", what, " of ",
                                     name.size(), " bytes (", QuoteClient(name),
                                     "); at most ", options.max_id_bytes,
                                     " are allowed (--max-id-bytes)"));
}

std::optional<Refusal> CheckGeneric(const v1::GenericObservation& g,
                                    const SessionOptions& options) {
  constexpr char kNumeric[] = "observation.generic.numeric";
  constexpr char kCategorical[] = "observation.generic.categorical";
  for (const auto& [name, value] : g.numeric()) {
    if (auto r = CheckGenericName(name, kNumeric, "name", options)) return r;
    if (!std::isfinite(value)) {
      const std::string field = absl::StrCat(kNumeric, "[\"", name, "\"]");
      return Invalid(
          field, absl::StrCat(kNumeric, "[", QuoteClient(name), "] is ", value,
                              "; it must be finite"));
    }
  }
  for (const auto& [name, value] : g.categorical()) {
    if (auto r = CheckGenericName(name, kCategorical, "name", options)) {
      return r;
    }
    if (auto r = CheckGenericName(value, kCategorical, "value", options)) {
      return r;
    }
  }
  return std::nullopt;
}

}  // namespace

std::optional<Refusal> CheckObservation(const v1::Observation& observation,
                                        bool manipulation,
                                        const StreamPosition& position,
                                        const SessionOptions& options) {
  if (manipulation && !observation.has_manipulation()) {
    return Invalid("observation.manipulation",
                   "observation.manipulation is missing (the model set's "
                   "encoder is manipulation/v1)");
  }
  if (!manipulation && !observation.has_generic()) {
    return Invalid("observation.generic",
                   "observation.generic is missing (the model set's encoder "
                   "is generic/v1)");
  }
  const double t = observation.t();
  if (!std::isfinite(t)) {
    return Invalid("observation.t",
                   absl::StrCat("observation.t is ", t, "; it must be finite"));
  }
  if (position.steps > 0 && !(t > position.last_t)) {
    return Invalid(
        "observation.t",
        absl::StrCat("observation.t ", t, " is not after the previous step's ",
                     position.last_t));
  }
  std::optional<Refusal> bad =
      manipulation ? CheckManipulation(observation.manipulation(), options)
                   : CheckGeneric(observation.generic(), options);
  if (bad) return bad;
  if (position.steps >= options.max_steps) {
    return Refusal{absl::StatusCode::kResourceExhausted, "observation",
                   absl::StrCat("max_steps ", options.max_steps,
                                " reached (--max-steps)")};
  }
  return std::nullopt;
}

std::optional<Refusal> CheckPlanEvent(const v1::PlanEvent& event,
                                      const StreamPosition& position,
                                      const SessionOptions& options) {
  if (event.kind() == v1::PlanEvent::KIND_UNSPECIFIED ||
      !v1::PlanEvent::Kind_IsValid(event.kind())) {
    return Invalid("plan.kind",
                   absl::StrCat("plan.kind ", event.kind(),
                                " is not a known kind (ACTION_START, "
                                "ACTION_PHASE, ACTION_END, ANOMALY_DETECTED)"));
  }
  if (!v1::ActionType_IsValid(event.action().type())) {
    return Invalid("plan.action.type",
                   absl::StrCat("plan.action.type ", event.action().type(),
                                " is not a known action"));
  }
  if (event.action().phase() > kMaxActionPhase) {
    return Invalid("plan.action.phase",
                   absl::StrCat("plan.action.phase is ", event.action().phase(),
                                "; phases are 0..", kMaxActionPhase));
  }
  if (auto r = CheckAction(event.action(), "plan.action", options)) return r;
  if (event.note().size() > options.max_note_bytes) {
    return CheckLength(event.note(), "plan.note", options.max_note_bytes,
                       "--max-note-bytes");
  }
  const double t = event.t();
  if (!std::isfinite(t)) {
    return Invalid("plan.t",
                   absl::StrCat("plan.t is ", t, "; it must be finite"));
  }
  if (position.any_plan && t < position.last_plan_t) {
    return Invalid("plan.t", absl::StrCat("plan.t ", t,
                                          " is before the previous plan "
                                          "event's ",
                                          position.last_plan_t));
  }
  if (position.plan_events >= options.max_plan_events) {
    return Refusal{absl::StatusCode::kResourceExhausted, "plan",
                   absl::StrCat("max_plan_events ", options.max_plan_events,
                                " reached (--max-plan-events)")};
  }
  return std::nullopt;
}

std::optional<Refusal> CheckLength(absl::string_view value,
                                   const std::string& field, size_t limit,
                                   const char* flag) {
  if (value.size() <= limit) return std::nullopt;
  return Invalid(field, absl::StrCat(field, " is ", value.size(), " bytes (",
                                     QuoteClient(value), "); at most ", limit,
                                     " are allowed", flag[0] ? " (" : "", flag,
                                     flag[0] ? ")" : ""));
}

std::optional<Refusal> CheckNewObjects(
    const v1::ManipulationObservation& m,
    const absl::flat_hash_set<std::string>& known,
    const SessionOptions& options) {
  size_t added = 0;
  for (int i = 0; i < m.objects_size(); ++i) {
    const std::string& id = m.objects(i).id();
    if (known.contains(id)) continue;
    // A repeated new id counts once (the encoder refuses repeats anyway).
    bool repeat = false;
    for (int j = 0; j < i && !repeat; ++j) repeat = m.objects(j).id() == id;
    if (repeat) continue;
    if (known.size() + ++added > options.max_episode_objects) {
      const std::string field =
          absl::StrCat("observation.manipulation.objects[", i, "].id");
      return Refusal{absl::StatusCode::kResourceExhausted, field,
                     absl::StrCat(field, " ", QuoteClient(id),
                                  " would be object ", known.size() + added,
                                  " of the episode; a session "
                                  "follows at most ",
                                  options.max_episode_objects,
                                  " (--max-episode-objects)")};
    }
  }
  return std::nullopt;
}

std::optional<Refusal> CheckKeptText(uint64_t kept, uint64_t more,
                                     const std::string& field,
                                     const SessionOptions& options) {
  if (kept + more <= options.max_session_text_bytes) return std::nullopt;
  return Refusal{
      absl::StatusCode::kResourceExhausted, field,
      absl::StrCat(field, ": the session keeps ", kept,
                   " bytes of names and notes already and this "
                   "adds ",
                   more, "; at most ", options.max_session_text_bytes,
                   " are kept per session "
                   "(--max-session-text-bytes)")};
}

Refusal EncoderRefusal(const absl::Status& status) {
  const std::string message(status.message());
  std::string field = message.substr(0, message.find(' '));
  if (field.rfind("observation", 0) != 0) field = "observation";
  return Refusal{status.code(), std::move(field), message};
}

}  // namespace wentwrong::service::session_internal
