// The expectation rules. Each instance of a rule (one hold, one placement,
// one untouched object) fires at most once, after `persistence` consecutive
// violating steps; a step without evidence (the object occluded or not
// seen) neither counts nor resets.
#include "engine/detect/expectations.h"

#include <cmath>
#include <utility>
#include <vector>

#include "absl/container/flat_hash_map.h"
#include "absl/strings/str_format.h"

namespace wentwrong::detect {
namespace {

// Consecutive violations of one rule instance.
struct Counter {
  int run = 0;
  bool fired = false;
  // Counts a step; true when the rule fires at it.
  bool Update(bool violated, int persistence) {
    if (fired) return false;
    run = violated ? run + 1 : 0;
    if (run < persistence) return false;
    fired = true;
    return true;
  }
};

struct Placement {
  std::string object;
  std::string support;
  Counter counter;
};

struct ObjectTrack {
  bool resting = false;  // `rest` is valid
  v1::Vec3 rest;  // first position seen with YES since the arm let go of it
  Counter moved;
};

double Distance(const v1::Vec3& a, const v1::Vec3& b) {
  return std::hypot(a.x() - b.x(), a.y() - b.y(), a.z() - b.z());
}

const v1::ObjectBelief* FindObject(const v1::ManipulationObservation& obs,
                                   const std::string& id) {
  if (id.empty()) return nullptr;
  for (const v1::ObjectBelief& o : obs.objects()) {
    if (o.id() == id) return &o;
  }
  return nullptr;
}

}  // namespace

namespace {

// Whether the arm may be moving object `id` at this step: the target of a
// grasp or lift, the object held, the object being put down (until its
// release), and every object while a push is in contact (a push moves
// whatever the fingertips run into).
bool Handled(const std::string& id, const v1::ActionState& action, bool holding,
             const std::string& held) {
  const uint32_t phase = action.phase();
  switch (action.type()) {
    case v1::ACTION_TYPE_PUSH:
      if (phase >= 3) return true;
      break;
    case v1::ACTION_TYPE_PICK_UP:
      if (phase >= 4 && id == action.target()) return true;
      break;
    case v1::ACTION_TYPE_PUT_DOWN:
    case v1::ACTION_TYPE_PUT_DOWN_ON:
      if (phase <= 4 && id == action.target()) return true;
      break;
    default:
      break;
  }
  return holding && id == held;
}

// What a rule reports when it fires.
struct Firing {
  const char* rule;
  std::string object;
  std::string reason;
};

}  // namespace

struct ExpectationMonitor::State {
  // hold_after_pick_up: set from pick-up's lift phase until a release.
  bool holding = false;
  std::string held;
  Counter hold;
  // on_support_after_put_down_on: every placement made so far.
  std::vector<Placement> placements;
  // untouched_moved: per object id.
  absl::flat_hash_map<std::string, ObjectTrack> objects;

  // Each rule's step; appends to `fired` when the rule fires.
  void Hold(const v1::ManipulationObservation& obs,
            const v1::ActionState& action, const ExpectationOptions& options,
            std::vector<Firing>* fired);
  void Support(const v1::ManipulationObservation& obs,
               const v1::ActionState& action, int persistence,
               std::vector<Firing>* fired);
  void Motion(const v1::ManipulationObservation& obs,
              const v1::ActionState& action, const ExpectationOptions& options,
              std::vector<Firing>* fired);
};

void ExpectationMonitor::State::Hold(const v1::ManipulationObservation& obs,
                                     const v1::ActionState& action,
                                     const ExpectationOptions& options,
                                     std::vector<Firing>* fired) {
  const v1::ActionType type = action.type();
  const bool releasing = (type == v1::ACTION_TYPE_PUT_DOWN ||
                          type == v1::ACTION_TYPE_PUT_DOWN_ON) &&
                         action.phase() >= 4;
  const bool other_work =
      type == v1::ACTION_TYPE_PUSH ||
      type == v1::ACTION_TYPE_MOVE_TOWARDS_OBJECT ||
      (type == v1::ACTION_TYPE_PICK_UP && action.phase() < 5);
  if (type == v1::ACTION_TYPE_PICK_UP && action.phase() >= 5 &&
      (!holding || held != action.target())) {
    holding = true;
    held = action.target();
    hold = Counter{};
  } else if (releasing || other_work) {
    holding = false;
  }
  if (!holding) return;
  const bool closed = obs.gripper() == v1::GRIPPER_STATE_CLOSED;
  const bool violated = !closed || obs.gripper_force() < options.min_hold_force;
  if (hold.Update(violated, std::max(options.persistence, 1))) {
    fired->push_back(
        {"hold_after_pick_up", held,
         absl::StrFormat("%s: gripper %s, force %.1f after pick-up", held,
                         closed ? "closed" : "open", obs.gripper_force())});
  }
}

void ExpectationMonitor::State::Support(const v1::ManipulationObservation& obs,
                                        const v1::ActionState& action,
                                        int persistence,
                                        std::vector<Firing>* fired) {
  const bool put_down_on = action.type() == v1::ACTION_TYPE_PUT_DOWN_ON;
  // A put-down-on that has released its object adds a placement.
  if (put_down_on && action.phase() >= 5 && !action.target().empty() &&
      !action.support().empty()) {
    bool known = false;
    for (const Placement& p : placements) {
      known = known ||
              (p.object == action.target() && p.support == action.support());
    }
    if (!known) placements.push_back({action.target(), action.support(), {}});
  }
  // An action that takes up a placed object ends its placement.
  std::erase_if(placements, [&](const Placement& p) {
    return p.object == action.target() &&
           !(put_down_on && p.support == action.support());
  });
  for (Placement& p : placements) {
    // Evidence needs the object seen and its support believed present (a
    // world model relates an object only to a support it believes in).
    const v1::ObjectBelief* o = FindObject(obs, p.object);
    if (o == nullptr || o->existence() != v1::EXISTENCE_YES) continue;
    const v1::ObjectBelief* support = FindObject(obs, p.support);
    if (support == nullptr || support->existence() == v1::EXISTENCE_NO) {
      continue;
    }
    if (p.counter.Update(o->on() != p.support, persistence)) {
      fired->push_back(
          {"on_support_after_put_down_on", p.object,
           absl::StrFormat("%s: rests on %s, not on %s after put-down-on",
                           p.object, o->on().empty() ? "the table" : o->on(),
                           p.support)});
    }
  }
}

void ExpectationMonitor::State::Motion(const v1::ManipulationObservation& obs,
                                       const v1::ActionState& action,
                                       const ExpectationOptions& options,
                                       std::vector<Firing>* fired) {
  // Objects the arm is not handling stay where they came to rest.
  for (const v1::ObjectBelief& o : obs.objects()) {
    ObjectTrack& track = objects[o.id()];
    if (Handled(o.id(), action, holding, held)) {
      track.resting = false;
      track.moved.run = 0;
      continue;
    }
    if (o.existence() != v1::EXISTENCE_YES) continue;
    if (!track.resting) {
      track.resting = true;
      track.rest = o.position();
      continue;
    }
    const double d = Distance(o.position(), track.rest);
    if (track.moved.Update(d > options.max_untouched_motion_m,
                           std::max(options.persistence, 1))) {
      fired->push_back(
          {"untouched_moved", o.id(),
           absl::StrFormat("%s: moved %.3f m while the arm was not handling it",
                           o.id(), d)});
    }
  }
}

ExpectationMonitor::ExpectationMonitor(const ExpectationOptions& options)
    : options_(options), state_(std::make_unique<State>()) {}
ExpectationMonitor::~ExpectationMonitor() = default;
ExpectationMonitor::ExpectationMonitor(ExpectationMonitor&&) noexcept = default;
ExpectationMonitor& ExpectationMonitor::operator=(
    ExpectationMonitor&&) noexcept = default;

std::optional<Violation> ExpectationMonitor::Step(
    uint32_t step, const v1::ManipulationObservation& obs, double t,
    const v1::ActionState& action) {
  std::vector<Firing> fired;
  state_->Hold(obs, action, options_, &fired);
  state_->Support(obs, action, std::max(options_.persistence, 1), &fired);
  state_->Motion(obs, action, options_, &fired);
  if (fired.empty()) return std::nullopt;
  Firing& first = fired.front();
  return Violation{step, t, first.rule, std::move(first.object),
                   std::move(first.reason)};
}

}  // namespace wentwrong::detect
