#include "sim/actions.h"

#include <algorithm>
#include <cmath>

namespace wentwrong::sim {
namespace {

constexpr double kStepSeconds = 0.1;

// Smooth start and stop: position fraction after a fraction u of a motion.
double SmoothStep(double u) { return u * u * (3.0 - 2.0 * u); }

}  // namespace

int PhaseCount(v1::ActionType type) {
  switch (type) {
    case v1::ACTION_TYPE_MOVE_TOWARDS_OBJECT:
    case v1::ACTION_TYPE_MOVE_TO_LOCATION:
    case v1::ACTION_TYPE_PICK_UP:
      return 5;
    case v1::ACTION_TYPE_PUT_DOWN:
    case v1::ACTION_TYPE_PUT_DOWN_ON:
    case v1::ACTION_TYPE_PUSH:
      return 6;
    default:
      return 0;
  }
}

const char* PhaseName(v1::ActionType type, int phase) {
  static const char* const kMoveTowards[] = {"started", "planning", "moving",
                                             "aligning", "reached"};
  static const char* const kMoveTo[] = {"started", "planning", "moving",
                                        "settling", "reached"};
  static const char* const kPick[] = {"pick-started", "pick-approaching-object",
                                      "pick-gripper-open", "pick-grasping",
                                      "pick-lifting"};
  static const char* const kPut[] = {"started",   "moving",     "descending",
                                     "releasing", "retracting", "finished"};
  static const char* const kPush[] = {"started", "approaching", "descending",
                                      "pushing", "retracting",  "finished"};
  if (phase < 1 || phase > PhaseCount(type)) return "none";
  switch (type) {
    case v1::ACTION_TYPE_MOVE_TOWARDS_OBJECT:
      return kMoveTowards[phase - 1];
    case v1::ACTION_TYPE_MOVE_TO_LOCATION:
      return kMoveTo[phase - 1];
    case v1::ACTION_TYPE_PICK_UP:
      return kPick[phase - 1];
    case v1::ACTION_TYPE_PUT_DOWN:
    case v1::ACTION_TYPE_PUT_DOWN_ON:
      return kPut[phase - 1];
    case v1::ACTION_TYPE_PUSH:
      return kPush[phase - 1];
    default:
      return "none";
  }
}

Executor::Executor(std::vector<Action> plan, const ArmOptions& options,
                   const World& initial)
    : plan_(std::move(plan)), options_(options) {
  for (const ObjectState& o : initial.objects) map_[o.spec.id] = o.pos;
  from_ = to_ = initial.gripper;
}

Vec3d Executor::MapPos(const std::string& id) const {
  const auto it = map_.find(id);
  return it == map_.end() ? Vec3d{} : it->second;
}

double Executor::Height(const World& world, const std::string& id) const {
  const int i = world.Find(id);
  return i < 0 ? 0.0 : world.objects[i].spec.size.z;
}

int Executor::StillSteps(Rng& rng) const {
  return rng.UniformInt(options_.still_min_steps, options_.still_max_steps);
}

int Executor::MoveSteps(Vec3d from, Vec3d to, double speed) const {
  const double per_step = speed * speed_factor_ * kStepSeconds;
  return std::max(2, static_cast<int>(std::ceil(Norm(to - from) / per_step)));
}

void Executor::Abort(Vec3d home) {
  if (done()) return;
  abort_home_ = home;
  aborting_ = true;
}

void Executor::Grasp(World& world, ArmEvents& events) {
  const Vec3d g = world.gripper;
  for (size_t i = 0; i < world.objects.size(); ++i) {
    ObjectState& o = world.objects[i];
    if (!o.present || o.held || o.handled) continue;
    if (NormXy(o.pos - g) > options_.grasp_tolerance_m) continue;
    if (g.z < o.BottomZ() || g.z > o.TopZ() + 0.02) continue;
    o.held = true;
    o.on.clear();
    world.held = static_cast<int>(i);
    events.grasped = static_cast<int>(i);
    return;
  }
  events.grasp_missed = true;
}

void Executor::Release(World& world, ArmEvents& events) {
  if (world.held < 0) return;
  ObjectState& o = world.objects[world.held];
  double surface = 0.0;
  const int below =
      SurfaceBelow(world, o.pos.x, o.pos.y, o.BottomZ() + 0.005, world.held,
                   &surface, o.spec.size.x / 2.0, o.spec.size.y / 2.0);
  events.released = world.held;
  events.released_on = below;
  events.drop_height_m = std::max(0.0, o.BottomZ() - surface);
  o.held = false;
  o.pos.z = surface + o.spec.size.z / 2.0;
  o.on = below < 0 ? std::string() : world.objects[below].spec.id;
  map_[o.spec.id] = o.pos;
  world.held = -1;
}

Executor::Motion Executor::PlanMove(const World& world) const {
  const Action& a = plan_[index_];
  Motion m{world.gripper};
  if (a.type == v1::ACTION_TYPE_MOVE_TO_LOCATION) {
    if (phase_ == 3) m = {a.dest + Vec3d{0, 0, 0.04}, options_.speed_m_per_s};
    if (phase_ == 4) m = {a.dest, options_.slow_speed_m_per_s};
    return m;
  }
  const Vec3d t = MapPos(a.target);
  const double top = t.z + Height(world, a.target) / 2.0;
  if (phase_ == 3) {
    m = {{t.x, t.y, top + options_.hover_m + 0.05}, options_.speed_m_per_s};
  }
  if (phase_ == 4) {
    m = {{t.x, t.y, top + options_.hover_m}, options_.slow_speed_m_per_s};
  }
  return m;
}

Executor::Motion Executor::PlanPick(World& world, ArmEvents& events) {
  const Action& a = plan_[index_];
  const Vec3d g = world.gripper;
  const Vec3d t = MapPos(a.target);
  const double top = t.z + Height(world, a.target) / 2.0;
  const double slow = options_.slow_speed_m_per_s;
  Motion m{g};
  if (phase_ == 2) m = {{t.x, t.y, top + 0.04}, slow};
  if (phase_ == 3) m = {{t.x, t.y, top - options_.palm_clearance_m}, slow, +1};
  if (phase_ == 4) {
    m.finger = -1;
    Grasp(world, events);
  }
  if (phase_ == 5) m = {g + Vec3d{0, 0, options_.lift_m}, slow};
  return m;
}

Executor::Motion Executor::PlanPut(World& world, ArmEvents& events) {
  const Action& a = plan_[index_];
  const Vec3d g = world.gripper;
  const double h = world.held >= 0 ? world.objects[world.held].spec.size.z
                                   : Height(world, a.target);
  Vec3d dest = a.dest;
  double surface = 0.0;
  if (a.type == v1::ACTION_TYPE_PUT_DOWN_ON) {
    const Vec3d s = MapPos(a.support);
    dest = s + a.offset;
    surface = s.z + Height(world, a.support) / 2.0;
  }
  const double place_z = surface + h + options_.palm_clearance_m;
  const double slow = options_.slow_speed_m_per_s;
  Motion m{g};
  if (phase_ == 2) {
    m = {{dest.x, dest.y, std::max(g.z, place_z + options_.hover_m)},
         options_.speed_m_per_s};
  }
  if (phase_ == 3) m = {{dest.x, dest.y, place_z}, slow};
  if (phase_ == 4) {
    m.finger = +1;
    Release(world, events);
  }
  if (phase_ == 5) m = {g + Vec3d{0, 0, options_.hover_m}, slow};
  if (phase_ == 6) m.finger = -1;
  return m;
}

Executor::Motion Executor::PlanPush(const World& world) {
  const Action& a = plan_[index_];
  const Vec3d g = world.gripper;
  const Vec3d t = MapPos(a.target);
  const int i = world.Find(a.target);
  const double half =
      i < 0 ? 0.0
            : std::abs(a.axis.x) * world.objects[i].spec.size.x / 2.0 +
                  std::abs(a.axis.y) * world.objects[i].spec.size.y / 2.0;
  const Vec3d start = t - (half + options_.push_standoff_m) * a.axis;
  const double height = Height(world, a.target);
  const double push_z =
      std::min(0.025, height / 2.0) + options_.finger_length_m;
  const double slow = options_.slow_speed_m_per_s;
  Motion m{g};
  if (phase_ == 1) m.finger = -1;
  if (phase_ == 2) {
    m = {{start.x, start.y, t.z + height / 2.0 + options_.hover_m},
         options_.speed_m_per_s};
  }
  if (phase_ == 3) m = {{start.x, start.y, push_z}, slow};
  if (phase_ == 4) {
    const Vec3d end = t + (a.distance - half) * a.axis;
    m = {{end.x, end.y, push_z}, slow};
  }
  if (phase_ == 5) m = {g + Vec3d{0, 0, options_.hover_m}, slow};
  if (phase_ == 6) map_[a.target] = t + a.distance * a.axis;
  return m;
}

// Sets from_/to_/phase_steps_/finger_cmd_ for the phase that begins now.
void Executor::BeginPhase(World& world, Rng& rng, ArmEvents& events) {
  Motion m{world.gripper};
  switch (plan_[index_].type) {
    case v1::ACTION_TYPE_MOVE_TOWARDS_OBJECT:
    case v1::ACTION_TYPE_MOVE_TO_LOCATION:
      m = PlanMove(world);
      break;
    case v1::ACTION_TYPE_PICK_UP:
      m = PlanPick(world, events);
      break;
    case v1::ACTION_TYPE_PUT_DOWN:
    case v1::ACTION_TYPE_PUT_DOWN_ON:
      m = PlanPut(world, events);
      break;
    case v1::ACTION_TYPE_PUSH:
      m = PlanPush(world);
      break;
    default:
      break;
  }
  from_ = world.gripper;
  to_ = m.to;
  finger_cmd_ = m.finger;
  if (m.speed > 0.0) {
    phase_steps_ = MoveSteps(from_, to_, m.speed);
  } else if (finger_cmd_ != 0) {
    phase_steps_ =
        rng.UniformInt(options_.gripper_min_steps, options_.gripper_max_steps);
  } else {
    phase_steps_ = StillSteps(rng);
  }
  // Fingers that open while descending need the whole opening time.
  if (finger_cmd_ != 0) {
    phase_steps_ = std::max(phase_steps_, options_.gripper_min_steps);
  }
}

// Pushes every object the fingertips run into along the push axis.
void Executor::PushContacts(World& world, ArmEvents& events) const {
  const Action& a = plan_[index_];
  const Vec3d tip = world.gripper - Vec3d{0, 0, options_.finger_length_m};
  const Vec3d perp{-a.axis.y, a.axis.x, 0.0};
  for (ObjectState& o : world.objects) {
    if (!o.present || o.held || o.handled) continue;
    const Vec3d d = o.pos - tip;
    const double along = d.x * a.axis.x + d.y * a.axis.y;
    const double across = std::abs(d.x * perp.x + d.y * perp.y);
    const double half = std::abs(a.axis.x) * o.spec.size.x / 2.0 +
                        std::abs(a.axis.y) * o.spec.size.y / 2.0;
    const double half_across = std::abs(perp.x) * o.spec.size.x / 2.0 +
                               std::abs(perp.y) * o.spec.size.y / 2.0;
    const double reach = half + 0.01;  // fingertip radius
    if (along > -0.005 && along < reach && across < half_across + 0.01 &&
        tip.z < o.TopZ() && world.gripper.z > o.BottomZ()) {
      o.pos = o.pos + (reach - along) * a.axis;
      events.pushing = true;
    }
  }
}

// Moves the fingers towards their goal and sets the force they feel.
void Executor::UpdateFingers(World& world, ArmEvents& events) const {
  if (finger_cmd_ != 0) world.gripper_open = finger_cmd_ > 0;
  double goal = 0.0;
  if (world.gripper_open) {
    goal = 100.0;
  } else if (world.held >= 0) {
    const Vec3d s = world.objects[world.held].spec.size;
    goal = std::min(100.0, 100.0 * std::min(s.x, s.y) / options_.max_opening_m);
  }
  const double delta =
      std::clamp(goal - world.finger, -options_.finger_rate_per_step,
                 options_.finger_rate_per_step);
  world.finger += delta;
  events.fingers_moving = std::abs(delta) > 0.5;
  if (world.held >= 0 && std::abs(world.finger - goal) < 1.0) {
    world.grip_force_n =
        std::min(35.0, options_.grip_force_base_n +
                           options_.grip_force_per_kg_n *
                               world.objects[world.held].spec.mass_kg);
  } else if (events.pushing) {
    world.grip_force_n = options_.push_force_n;
  } else {
    world.grip_force_n = 0.0;
  }
}

// Ends the running action if its last phase is over and starts the next
// phase. False when the plan is done.
bool Executor::NextPhase(World& world, Rng& rng, ArmEvents& events) {
  if (aborting_) {
    // The running action stops at once; this step starts going home.
    aborting_ = false;
    Action go_home;
    go_home.type = v1::ACTION_TYPE_MOVE_TO_LOCATION;
    go_home.dest = abort_home_;
    plan_.resize(index_ + 1);
    plan_.push_back(go_home);
    ++index_;
    phase_ = 0;
  }
  if (phase_ > 0 && step_in_phase_ < phase_steps_) return true;
  if (phase_ > 0 && phase_ >= PhaseCount(plan_[index_].type)) {
    ++index_;
    phase_ = 0;
    if (done()) return false;
  }
  if (phase_ == 0) {
    speed_factor_ =
        rng.Uniform(1.0 - options_.speed_jitter, 1.0 + options_.speed_jitter);
  }
  ++phase_;
  step_in_phase_ = 0;
  BeginPhase(world, rng, events);
  return true;
}

ArmEvents Executor::Step(World& world, Rng& rng) {
  ArmEvents events;
  if (done() || !NextPhase(world, rng, events)) return events;
  ++step_in_phase_;
  const Vec3d before = world.gripper;
  const double u = static_cast<double>(step_in_phase_) / phase_steps_;
  world.gripper = from_ + SmoothStep(u) * (to_ - from_);
  events.moved_m = Norm(world.gripper - before);
  if (world.held >= 0) {
    ObjectState& o = world.objects[world.held];
    o.pos = world.gripper -
            Vec3d{0, 0, options_.palm_clearance_m + o.spec.size.z / 2.0};
  }
  if (plan_[index_].type == v1::ACTION_TYPE_PUSH && phase_ == 4) {
    PushContacts(world, events);
  }
  UpdateFingers(world, events);
  return events;
}

v1::ActionState Executor::State() const {
  v1::ActionState s;
  if (done() || phase_ == 0) return s;
  const Action& a = plan_[index_];
  s.set_type(a.type);
  s.set_phase(phase_);
  s.set_target(a.target);
  s.set_support(a.support);
  return s;
}

}  // namespace wentwrong::sim
