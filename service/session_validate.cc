#include "service/session_validate.h"

#include <cmath>

#include "absl/strings/str_cat.h"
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

std::optional<Refusal> CheckManipulation(const v1::ManipulationObservation& m,
                                         const SessionOptions& options) {
  const std::string p = "observation.manipulation.";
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

std::optional<Refusal> CheckGeneric(const v1::GenericObservation& g) {
  for (const auto& [name, value] : g.numeric()) {
    if (!std::isfinite(value)) {
      return Finite(
          value, absl::StrCat("observation.generic.numeric[\"", name, "\"]"));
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
                   : CheckGeneric(observation.generic());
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

Refusal EncoderRefusal(const absl::Status& status) {
  const std::string message(status.message());
  std::string field = message.substr(0, message.find(' '));
  if (field.rfind("observation", 0) != 0) field = "observation";
  return Refusal{status.code(), std::move(field), message};
}

}  // namespace wentwrong::service::session_internal
