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

struct ExpectationMonitor::State {
  // hold_after_pick_up: set from pick-up's lift phase until a release.
  bool holding = false;
  std::string held;
  Counter hold;
  // on_support_after_put_down_on: every placement made so far.
  std::vector<Placement> placements;
  // untouched_moved: per object id.
  absl::flat_hash_map<std::string, ObjectTrack> objects;
};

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

}  // namespace

ExpectationMonitor::ExpectationMonitor(const ExpectationOptions& options)
    : options_(options), state_(std::make_unique<State>()) {}
ExpectationMonitor::~ExpectationMonitor() = default;
ExpectationMonitor::ExpectationMonitor(ExpectationMonitor&&) noexcept = default;
ExpectationMonitor& ExpectationMonitor::operator=(
    ExpectationMonitor&&) noexcept = default;

std::optional<Violation> ExpectationMonitor::Step(
    uint32_t step, const v1::ManipulationObservation& obs, double t,
    const v1::ActionState& action) {
  State& s = *state_;
  const int persistence = std::max(options_.persistence, 1);
  std::optional<Violation> out;
  auto fire = [&](const char* rule, const std::string& object,
                  std::string reason) {
    if (out.has_value()) return;
    out = Violation{step, t, rule, object, std::move(reason)};
  };
  const v1::ActionType type = action.type();

  // Which hold is expected.
  const bool releasing = (type == v1::ACTION_TYPE_PUT_DOWN ||
                          type == v1::ACTION_TYPE_PUT_DOWN_ON) &&
                         action.phase() >= 4;
  const bool other_work =
      type == v1::ACTION_TYPE_PUSH ||
      type == v1::ACTION_TYPE_MOVE_TOWARDS_OBJECT ||
      (type == v1::ACTION_TYPE_PICK_UP && action.phase() < 5);
  if (type == v1::ACTION_TYPE_PICK_UP && action.phase() >= 5 &&
      (!s.holding || s.held != action.target())) {
    s.holding = true;
    s.held = action.target();
    s.hold = Counter{};
  } else if (releasing || other_work) {
    s.holding = false;
  }
  if (s.holding) {
    const bool closed = obs.gripper() == v1::GRIPPER_STATE_CLOSED;
    const bool violated =
        !closed || obs.gripper_force() < options_.min_hold_force;
    if (s.hold.Update(violated, persistence)) {
      fire("hold_after_pick_up", s.held,
           absl::StrFormat("%s: gripper %s, force %.1f after pick-up", s.held,
                           closed ? "closed" : "open", obs.gripper_force()));
    }
  }

  // A put-down-on that has released its object adds a placement.
  if (type == v1::ACTION_TYPE_PUT_DOWN_ON && action.phase() >= 5 &&
      !action.target().empty() && !action.support().empty()) {
    bool known = false;
    for (const Placement& p : s.placements) {
      known = known ||
              (p.object == action.target() && p.support == action.support());
    }
    if (!known) s.placements.push_back({action.target(), action.support(), {}});
  }
  // An action that takes up a placed object ends its placement.
  for (size_t i = 0; i < s.placements.size();) {
    const Placement& p = s.placements[i];
    const bool retaken =
        p.object == action.target() &&
        !(type == v1::ACTION_TYPE_PUT_DOWN_ON && p.support == action.support());
    if (retaken) {
      s.placements.erase(s.placements.begin() + i);
    } else {
      ++i;
    }
  }
  for (Placement& p : s.placements) {
    // Evidence needs the object seen and its support believed present (a
    // world model relates an object only to a support it believes in).
    const v1::ObjectBelief* o = FindObject(obs, p.object);
    if (o == nullptr || o->existence() != v1::EXISTENCE_YES) continue;
    const v1::ObjectBelief* support = FindObject(obs, p.support);
    if (support == nullptr || support->existence() == v1::EXISTENCE_NO) {
      continue;
    }
    const bool violated = o->on() != p.support;
    if (p.counter.Update(violated, persistence)) {
      fire("on_support_after_put_down_on", p.object,
           absl::StrFormat("%s: rests on %s, not on %s after put-down-on",
                           p.object, o->on().empty() ? "the table" : o->on(),
                           p.support));
    }
  }

  // Objects the arm is not handling stay where they came to rest.
  for (const v1::ObjectBelief& o : obs.objects()) {
    ObjectTrack& track = s.objects[o.id()];
    if (Handled(o.id(), action, s.holding, s.held)) {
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
    if (track.moved.Update(d > options_.max_untouched_motion_m, persistence)) {
      fire("untouched_moved", o.id(),
           absl::StrFormat("%s: moved %.3f m while the arm was not handling it",
                           o.id(), d));
    }
  }
  return out;
}

}  // namespace wentwrong::detect
