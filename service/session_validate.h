// Checks a session runs on a request before it changes any state. Private
// to service/session*.cc.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include "absl/strings/string_view.h"

#include "absl/container/flat_hash_set.h"

#include "absl/status/status.h"
#include "service/session.h"
#include "wentwrong/v1/service.pb.h"

namespace wentwrong::service::session_internal {

// Why a request is refused: a google.rpc.Code (absl::StatusCode has the
// same numbers), the field at fault and a message without the seq prefix.
struct Refusal {
  absl::StatusCode code = absl::StatusCode::kInvalidArgument;
  std::string field;
  std::string message;
};

// What the session has accepted so far, for the checks.
struct StreamPosition {
  uint32_t steps = 0;  // observations accepted
  double last_t = 0;   // t of the last accepted observation (steps > 0)
  uint32_t plan_events = 0;
  bool any_plan = false;   // a plan event was accepted
  double last_plan_t = 0;  // t of the last accepted plan event
};

// INVALID_ARGUMENT naming `field` when `value` has more than `limit` bytes
// (the message quotes a bounded prefix and names `flag`, if not empty).
std::optional<Refusal> CheckLength(absl::string_view value,
                                   const std::string& field, size_t limit,
                                   const char* flag);

// RESOURCE_EXHAUSTED naming the object when the ids of `m` not in `known`
// would bring the episode's distinct objects past max_episode_objects.
std::optional<Refusal> CheckNewObjects(
    const v1::ManipulationObservation& m,
    const absl::flat_hash_set<std::string>& known,
    const SessionOptions& options);

// RESOURCE_EXHAUSTED naming `field` when keeping `more` bytes of client
// strings on top of `kept` passes max_session_text_bytes.
std::optional<Refusal> CheckKeptText(uint64_t kept, uint64_t more,
                                     const std::string& field,
                                     const SessionOptions& options);

// The observation checks, in order: its kind matches the model set's
// encoder (`manipulation`: manipulation/v1, else generic/v1); t is finite
// and after the previous step's; every name (action target and support,
// object id, type and on; generic names and categories) at most
// max_id_bytes; every number is finite; at most max_objects objects; fewer
// than max_steps steps so far.
std::optional<Refusal> CheckObservation(const v1::Observation& observation,
                                        bool manipulation,
                                        const StreamPosition& position,
                                        const SessionOptions& options);

// A plan event's checks: a known kind, a known action type and phase, a
// target and support of at most max_id_bytes, a note of at most
// max_note_bytes, a finite t not before the previous plan event's, fewer than
// max_plan_events plan events so far.
std::optional<Refusal> CheckPlanEvent(const v1::PlanEvent& event,
                                      const StreamPosition& position,
                                      const SessionOptions& options);

// The refusal for an encoder error: the field is the message's first word
// when it names one ("observation.manipulation.objects[2] has no id").
Refusal EncoderRefusal(const absl::Status& status);

}  // namespace wentwrong::service::session_internal
