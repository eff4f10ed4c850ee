#include "sim/scenario.h"

#include <algorithm>
#include <cmath>
#include <numbers>

#include "absl/strings/str_format.h"
#include "engine/core/status_macros.h"

namespace wentwrong::sim {
namespace {

constexpr int kMaxTries = 2000;

double Radius(const ObjectSpec& s) {
  return std::sqrt(s.size.x * s.size.x + s.size.y * s.size.y) / 2.0;
}

// Whether an object of footprint radius r at p stays clear of every object
// of `world` other than `skip`.
bool Clear(const World& world, const WorldOptions& o, Vec3d p, double r,
           int skip) {
  for (size_t i = 0; i < world.objects.size(); ++i) {
    if (static_cast<int>(i) == skip) continue;
    const ObjectState& other = world.objects[i];
    if (NormXy(other.pos - p) < r + Radius(other.spec) + o.layout_clearance_m) {
      return false;
    }
  }
  return true;
}

bool InLayout(const WorldOptions& o, Vec3d p) {
  return p.x >= o.layout_x_min && p.x <= o.layout_x_max &&
         p.y >= o.layout_y_min && p.y <= o.layout_y_max;
}

// A free resting place for object `i` on the layout area, or false.
bool FreeSpot(const World& world, const WorldOptions& o, int i, Rng& rng,
              Vec3d* out) {
  const ObjectSpec& s = world.objects[i].spec;
  for (int k = 0; k < kMaxTries; ++k) {
    const Vec3d p{rng.Uniform(o.layout_x_min, o.layout_x_max),
                  rng.Uniform(o.layout_y_min, o.layout_y_max), s.size.z / 2.0};
    if (Clear(world, o, p, Radius(s), i)) {
      *out = p;
      return true;
    }
  }
  return false;
}

absl::StatusOr<World> Layout(const WorldOptions& o, Rng& rng) {
  std::vector<ObjectSpec> all = Catalogue(o);
  std::vector<ObjectSpec> household(all.begin() + 3, all.end());
  // A partial Fisher-Yates shuffle picks the household objects present.
  const int k = rng.UniformInt(o.min_household, o.max_household);
  for (int i = 0; i < k && i < static_cast<int>(household.size()); ++i) {
    std::swap(household[i], household[rng.UniformInt(i, household.size() - 1)]);
  }
  for (int attempt = 0; attempt < 50; ++attempt) {
    World world;
    world.gripper = {o.home_x, o.home_y, o.home_z};
    std::vector<ObjectSpec> specs(all.begin(), all.begin() + 3);
    for (int i = 0; i < k && i < static_cast<int>(household.size()); ++i) {
      specs.push_back(household[i]);
    }
    bool ok = true;
    for (const ObjectSpec& s : specs) {
      ObjectState state;
      state.spec = s;
      world.objects.push_back(state);
      const int i = static_cast<int>(world.objects.size()) - 1;
      world.objects[i].pos = {1e3 * (i + 1), 0, 0};  // far until placed
      Vec3d p;
      if (!FreeSpot(world, o, i, rng, &p)) {
        ok = false;
        break;
      }
      world.objects[i].pos = p;
    }
    // Every object is in sight at the start.
    for (int i = 0; ok && i < static_cast<int>(world.objects.size()); ++i) {
      ok = !HiddenBehind(world, o, i);
    }
    if (ok) return world;
  }
  return absl::InternalError("simulator: no table layout fits the objects");
}

Action MoveTowards(const std::string& id) {
  Action a;
  a.type = v1::ACTION_TYPE_MOVE_TOWARDS_OBJECT;
  a.target = id;
  return a;
}

Action MoveTo(Vec3d dest) {
  Action a;
  a.type = v1::ACTION_TYPE_MOVE_TO_LOCATION;
  a.dest = dest;
  return a;
}

Action PickUp(const std::string& id) {
  Action a;
  a.type = v1::ACTION_TYPE_PICK_UP;
  a.target = id;
  return a;
}

Vec3d Home(const WorldOptions& o) { return {o.home_x, o.home_y, o.home_z}; }

// Sometimes the plan starts by moving to a ready pose over the table.
void MaybeReadyPose(const WorldOptions& o, Rng& rng, EpisodeSpec& spec) {
  if (rng.Bernoulli(0.3)) {
    spec.plan.push_back(MoveTo({0.45, rng.Uniform(-0.15, 0.15), 0.32}));
  }
}

// A push of object i along an axis that keeps it on the layout area.
bool AddPush(const WorldOptions& o, Rng& rng, World& world, int i,
             EpisodeSpec& spec) {
  static const Vec3d kAxes[] = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}};
  const ObjectState& obj = world.objects[i];
  for (int k = 0; k < 40; ++k) {
    const Vec3d axis = kAxes[rng.UniformInt(0, 3)];
    const double distance = rng.Uniform(0.08, 0.20);
    const Vec3d end = obj.pos + distance * axis;
    if (!InLayout(o, end) || !Clear(world, o, end, Radius(obj.spec), i)) {
      continue;
    }
    Action push;
    push.type = v1::ACTION_TYPE_PUSH;
    push.target = obj.spec.id;
    push.axis = axis;
    push.distance = distance;
    spec.plan.push_back(MoveTowards(obj.spec.id));
    spec.plan.push_back(push);
    // Later choices see the object where the push will leave it.
    world.objects[i].pos = end;
    return true;
  }
  return false;
}

}  // namespace

const char* ScenarioName(Scenario scenario) {
  switch (scenario) {
    case Scenario::kPush:
      return "push";
    case Scenario::kPick:
      return "pick";
    case Scenario::kTower:
      return "tower";
  }
  return "?";
}

const char* CauseName(Cause cause) {
  switch (cause) {
    case Cause::kSafe:
      return "SAFE";
    case Cause::kLoc:
      return "LOC";
    case Cause::kDis:
      return "DIS";
    case Cause::kUnb:
      return "UNB";
    case Cause::kSlip:
      return "SLIP";
  }
  return "?";
}

namespace {

// Where in the plan a person may act on an object: phases
// [first_phase, last_phase] of action `action`, and the phase by which the
// robot would touch it.
struct Window {
  int action = 0;
  int first_phase = 1;
  int last_phase = 1;
};
struct Target {
  int object = -1;
  std::vector<Window> windows;
  int deadline_action = -1;
  int deadline_phase = 0;
  bool stacked = false;  // stands on the tower when the hand comes
};

// Appends move-towards(X) and pick-up(X); returns X's windows.
Target AddApproachAndPick(const World& world, int i, EpisodeSpec& spec) {
  const std::string& id = world.objects[i].spec.id;
  Target t;
  t.object = i;
  const int mto = static_cast<int>(spec.plan.size());
  spec.plan.push_back(MoveTowards(id));
  spec.plan.push_back(PickUp(id));
  t.windows = {{mto, 2, 5}, {mto + 1, 1, 2}};
  t.deadline_action = mto + 1;
  t.deadline_phase = 3;
  return t;
}

absl::StatusOr<std::vector<Target>> BuildPush(const WorldOptions& o, Rng& rng,
                                              EpisodeSpec& spec) {
  World scratch = spec.world;
  const int i = rng.UniformInt(0, scratch.objects.size() - 1);
  MaybeReadyPose(o, rng, spec);
  const int mto = static_cast<int>(spec.plan.size());
  if (!AddPush(o, rng, scratch, i, spec)) {
    return absl::InternalError("simulator: no room to push");
  }
  if (rng.Bernoulli(0.25)) AddPush(o, rng, scratch, i, spec);
  spec.plan.push_back(MoveTo(Home(o)));
  Target t;
  t.object = i;
  t.windows = {{mto, 2, 5}, {mto + 1, 1, 2}};
  t.deadline_action = mto + 1;
  t.deadline_phase = 3;
  spec.note = absl::StrFormat("push %s", scratch.objects[i].spec.id);
  return std::vector<Target>{t};
}

absl::StatusOr<std::vector<Target>> BuildPick(const WorldOptions& o, Rng& rng,
                                              EpisodeSpec& spec) {
  World& world = spec.world;
  const int i = rng.UniformInt(0, world.objects.size() - 1);
  const std::string& id = world.objects[i].spec.id;
  MaybeReadyPose(o, rng, spec);
  Target t = AddApproachAndPick(world, i, spec);
  if (rng.Bernoulli(0.5)) {
    spec.plan.push_back(
        MoveTo({rng.Uniform(0.40, 0.55), rng.Uniform(-0.20, 0.20),
                rng.Uniform(0.30, 0.40)}));
  }
  spec.note = absl::StrFormat("pick %s", id);
  if (rng.Bernoulli(0.6)) {
    Vec3d dest;
    if (FreeSpot(world, o, i, rng, &dest)) {
      Action put;
      put.type = v1::ACTION_TYPE_PUT_DOWN;
      put.target = id;
      put.dest = dest;
      spec.plan.push_back(put);
      spec.note += " and put it down";
    }
  }
  spec.plan.push_back(MoveTo(Home(o)));
  return std::vector<Target>{t};
}

// Metres as millimetres rounded to 0.1, without "-0.0".
double Mm(double m) {
  const double r = std::round(m * 1e4) / 10.0;
  return r == 0.0 ? 0.0 : r;
}

Vec3d Polar(double magnitude, double angle) {
  return {magnitude * std::cos(angle), magnitude * std::sin(angle), 0.0};
}

enum class TowerKind { kCentred, kOffsetHolds, kFallsSecond, kFallsFirst };

// One draw of the offsets of the two put-down-on placements (first on the
// base, second on the first) for a tower of `kind`.
void DrawOffsets(TowerKind kind, const TowerOptions& t, Rng& rng, Vec3d* first,
                 Vec3d* second) {
  const double pi = std::numbers::pi;
  switch (kind) {
    case TowerKind::kFallsFirst: {
      // Overhang along a side: one component beyond the half width.
      const double main =
          rng.Uniform(t.unb_overhang_min_m, t.unb_overhang_max_m);
      const Vec3d v{main, main * rng.Uniform(-0.3, 0.3), 0.0};
      const bool swap = rng.Bernoulli(0.5);
      *first = {rng.Sign() * (swap ? v.y : v.x),
                rng.Sign() * (swap ? v.x : v.y), 0.0};
      *second = {};
      return;
    }
    case TowerKind::kFallsSecond: {
      const double a = rng.Uniform(0.0, 2.0 * pi);
      *first = Polar(rng.Uniform(t.unb_first_min_m, t.unb_first_max_m), a);
      *second = Polar(rng.Uniform(t.unb_second_min_m, t.unb_second_max_m),
                      a + rng.Normal(0.0, 0.4));
      return;
    }
    case TowerKind::kOffsetHolds:
      *first = Polar(rng.Uniform(t.safe_offset_min_m, t.safe_offset_max_m),
                     rng.Uniform(0.0, 2.0 * pi));
      *second = Polar(rng.Uniform(t.safe_offset_min_m, t.safe_offset_max_m),
                      rng.Uniform(0.0, 2.0 * pi));
      return;
    case TowerKind::kCentred: {
      auto noise = [&] {
        const double s = t.centred_noise_m;
        return std::clamp(rng.Normal(0.0, s), -3 * s, 3 * s);
      };
      *first = {noise(), noise(), 0.0};
      *second = {noise(), noise(), 0.0};
      return;
    }
  }
}

// Offsets drawn until the stability rule gives the wanted outcome: the
// tower holds (`fall_after` -1), or the base fails after `fall_after`
// placements with the stack below holding.
absl::Status TowerOffsets(Cause cause, bool offset_tower, const TowerOptions& t,
                          double block, Rng& rng, Vec3d* first, Vec3d* second,
                          int* fall_after) {
  const double half = block / 2.0;
  auto outcome = [&](int placed) {
    std::vector<StackLevel> levels = {{0, 0, half, half, 1.0},
                                      {first->x, first->y, half, half, 1.0}};
    if (placed == 2) {
      levels.push_back(
          {first->x + second->x, first->y + second->y, half, half, 1.0});
    }
    return LowestFailingLevel(levels);
  };
  TowerKind kind = offset_tower ? TowerKind::kOffsetHolds : TowerKind::kCentred;
  if (cause == Cause::kUnb) {
    kind = rng.Bernoulli(t.unb_first_falls_prob) ? TowerKind::kFallsFirst
                                                 : TowerKind::kFallsSecond;
  }
  *fall_after = kind == TowerKind::kFallsFirst    ? 1
                : kind == TowerKind::kFallsSecond ? 2
                                                  : -1;
  for (int k = 0; k < kMaxTries; ++k) {
    DrawOffsets(kind, t, rng, first, second);
    const bool ok = *fall_after == 1   ? outcome(1) == 0
                    : *fall_after == 2 ? outcome(1) == -1 && outcome(2) == 0
                                       : outcome(1) == -1 && outcome(2) == -1;
    if (ok) return absl::OkStatus();
  }
  return absl::InternalError("simulator: no tower offsets fit the cause");
}

// Plan: pick the second block, put it down on the base, pick the third, put
// it down on the second, go home. Targets: the second block, the third
// block, the base while the arm brings the second block, and the second
// block standing on the base.
absl::StatusOr<std::vector<Target>> BuildTower(Cause cause, bool offset_tower,
                                               const WorldOptions& o,
                                               const TowerOptions& t, Rng& rng,
                                               EpisodeSpec& spec) {
  World& world = spec.world;
  int order[3] = {0, 1, 2};
  for (int i = 0; i < 2; ++i) std::swap(order[i], order[rng.UniformInt(i, 2)]);
  const std::string base = world.objects[order[0]].spec.id;
  const std::string b1 = world.objects[order[1]].spec.id;
  const std::string b2 = world.objects[order[2]].spec.id;
  Vec3d first;
  Vec3d second;
  int fall_after = -1;
  WW_RETURN_IF_ERROR(TowerOffsets(cause, offset_tower, t, o.block_size_m, rng,
                                  &first, &second, &fall_after));
  MaybeReadyPose(o, rng, spec);
  std::vector<Target> targets;
  targets.push_back(AddApproachAndPick(world, order[1], spec));
  Action put1;
  put1.type = v1::ACTION_TYPE_PUT_DOWN_ON;
  put1.target = b1;
  put1.support = base;
  put1.offset = first;
  const int put1_index = static_cast<int>(spec.plan.size());
  spec.plan.push_back(put1);
  targets.push_back(AddApproachAndPick(world, order[2], spec));
  Action put2 = put1;
  put2.target = b2;
  put2.support = b1;
  put2.offset = second;
  spec.plan.push_back(put2);
  spec.plan.push_back(MoveTo(Home(o)));
  Target support;
  support.object = order[0];
  support.windows = {{put1_index, 1, 2}};
  support.deadline_action = put1_index;
  support.deadline_phase = 3;
  targets.push_back(support);
  // The second block once it stands on the base, while the arm fetches the
  // third: a hand takes it off the tower.
  Target placed;
  placed.object = order[1];
  placed.windows = {{put1_index + 1, 1, 5}, {put1_index + 2, 1, 2}};
  placed.deadline_action = put1_index + 3;
  placed.deadline_phase = 3;
  placed.stacked = true;
  targets.push_back(placed);
  if (fall_after > 0) spec.cause_action = put1_index;
  spec.note = absl::StrFormat(
      "tower %s on %s (offset %.1f, %.1f mm), %s on %s (offset %.1f, %.1f "
      "mm)",
      b1, base, Mm(first.x), Mm(first.y), b2, b1, Mm(second.x), Mm(second.y));
  if (fall_after == 1) spec.note += "; falls at the first placement";
  if (fall_after == 2) spec.note += "; falls at the second placement";
  return targets;
}

// An exit point out of the camera's view.
Vec3d OutOfView(const WorldOptions& o, Vec3d from, Rng& rng) {
  const double z = rng.Uniform(0.20, 0.40);
  switch (rng.UniformInt(0, 2)) {
    case 0:
      return {from.x + rng.Uniform(-0.1, 0.1), o.view_y_max + 0.15, z};
    case 1:
      return {from.x + rng.Uniform(-0.1, 0.1), o.view_y_min - 0.15, z};
    default:
      return {o.view_x_max + 0.15, from.y + rng.Uniform(-0.1, 0.1), z};
  }
}

// Which object the hand takes: the action's target (in a tower: the next
// block, the stacked block, or for LOC the base) or, for DIS, sometimes an
// object the plan does not touch, with its trigger windows. `other` tells
// which.
Target ChooseTarget(Cause cause, const std::vector<Target>& targets,
                    const InterventionOptions& h, const EpisodeSpec& spec,
                    Rng& rng, bool* other) {
  // Towers list [second block, third block, base, second block on the
  // base]; the base is only moved.
  const bool tower = spec.scenario == Scenario::kTower;
  Target target = targets[rng.UniformInt(0, tower ? 1 : 0)];
  if (tower && rng.Bernoulli(h.tower_stacked_prob)) {
    target = targets[3];
  } else if (tower && cause == Cause::kLoc &&
             rng.Bernoulli(h.tower_loc_support_prob)) {
    target = targets[2];
  }
  *other = false;
  if (cause != Cause::kDis || !rng.Bernoulli(h.dis_other_object_prob)) {
    return target;
  }
  // Anything the plan does not touch (in a tower: a household object).
  std::vector<int> others;
  for (int i = 0; i < static_cast<int>(spec.world.objects.size()); ++i) {
    bool used = false;
    for (const Target& t : targets) used = used || t.object == i;
    if (!used) others.push_back(i);
  }
  if (others.empty()) return target;
  *other = true;
  Target any;
  any.object = others[rng.UniformInt(0, others.size() - 1)];
  const int a = rng.UniformInt(0, spec.plan.size() - 2);
  any.windows = {{a, 1, PhaseCount(spec.plan[a].type)}};
  return any;
}

// LOC: a free resting place 8-25 cm from `from` on the layout area.
absl::StatusOr<Vec3d> LocDestination(const EpisodeSpec& spec, int object,
                                     Vec3d from, const WorldOptions& o,
                                     const InterventionOptions& h, Rng& rng) {
  const double r = Radius(spec.world.objects[object].spec);
  for (int k = 0; k < kMaxTries; ++k) {
    const Vec3d to = from + Polar(rng.Uniform(h.loc_min_displacement_m,
                                              h.loc_max_displacement_m),
                                  rng.Uniform(0.0, 2.0 * std::numbers::pi));
    if (InLayout(o, to) && Clear(spec.world, o, to, r, object)) {
      return Vec3d{to.x, to.y, from.z};
    }
  }
  return absl::InternalError("simulator: no room to move to");
}

absl::Status AddIntervention(Cause cause, const std::vector<Target>& targets,
                             const WorldOptions& o,
                             const InterventionOptions& h, Rng& rng,
                             EpisodeSpec& spec) {
  InterventionSpec& iv = spec.intervention;
  iv.kind = cause;
  iv.lift_m = rng.Uniform(h.lift_min_m, h.lift_max_m);
  iv.speed_m_per_s =
      rng.Uniform(h.hand_speed_min_m_per_s, h.hand_speed_max_m_per_s);
  iv.delay_steps = rng.UniformInt(0, h.max_delay_steps);
  bool other = false;
  const Target target = ChooseTarget(cause, targets, h, spec, rng, &other);
  const Window& w =
      target.windows[rng.UniformInt(0, target.windows.size() - 1)];
  iv.object = spec.world.objects[target.object].spec.id;
  iv.trigger_action = w.action;
  iv.trigger_phase = rng.UniformInt(w.first_phase, w.last_phase);
  iv.deadline_action = target.deadline_action;
  iv.deadline_phase = target.deadline_phase;
  // A stacked block leaves the tower, which stands on the base; it is set
  // down on the table.
  const Vec3d from =
      spec.world.objects[target.stacked ? targets[2].object : target.object]
          .pos;
  const char* during = other ? "takes (not the target)" : "takes";
  if (cause == Cause::kLoc) {
    iv.drop_sound = rng.Bernoulli(h.loc_drop_sound_prob);
    WW_ASSIGN_OR_RETURN(iv.destination,
                        LocDestination(spec, target.object, from, o, h, rng));
    during = "moves";
  } else {
    iv.destination = OutOfView(o, from, rng);
  }
  if (target.stacked) {
    during = cause == Cause::kLoc ? "moves (off the tower)"
                                  : "takes (off the tower)";
  }
  spec.note += absl::StrFormat(
      "; %s: a hand %s %s at %.2f m/s from %s phase %d +%d steps",
      CauseName(cause), during, iv.object, iv.speed_m_per_s,
      v1::ActionType_Name(spec.plan[iv.trigger_action].type), iv.trigger_phase,
      iv.delay_steps);
  if (cause == Cause::kLoc) {
    spec.note += absl::StrFormat(" to %.0f mm away%s",
                                 1e3 * NormXy(iv.destination - from),
                                 iv.drop_sound ? ", set down audibly" : "");
  }
  return absl::OkStatus();
}

// SLIP: the object of one of the plan's pick-ups (in a tower the second or
// the third block) slips while the arm lifts or carries it.
void AddSlip(const std::vector<Target>& targets, const InterventionOptions& h,
             Rng& rng, EpisodeSpec& spec) {
  const bool tower = spec.scenario == Scenario::kTower;
  const Target& target = targets[rng.UniformInt(0, tower ? 1 : 0)];
  InterventionSpec& iv = spec.intervention;
  iv.kind = Cause::kSlip;
  iv.object = spec.world.objects[target.object].spec.id;
  iv.trigger_action = target.deadline_action;  // the pick-up
  iv.trigger_phase = 5;                        // lifting
  iv.delay_steps =
      rng.UniformInt(h.slip_min_delay_steps, h.slip_max_delay_steps);
  iv.deadline_action = target.deadline_action + 1;
  iv.deadline_phase = 3;
  spec.note += absl::StrFormat(
      "; SLIP: %s slips out of the gripper %d steps into the lift", iv.object,
      iv.delay_steps);
}

absl::StatusOr<EpisodeSpec> TrySample(Scenario scenario, Cause cause,
                                      bool offset_tower,
                                      const WorldOptions& world,
                                      const InterventionOptions& hand,
                                      const TowerOptions& tower, Rng& rng) {
  EpisodeSpec spec;
  spec.scenario = scenario;
  spec.cause = cause;
  WW_ASSIGN_OR_RETURN(spec.world, Layout(world, rng));
  absl::StatusOr<std::vector<Target>> targets;
  switch (scenario) {
    case Scenario::kPush:
      targets = BuildPush(world, rng, spec);
      break;
    case Scenario::kPick:
      targets = BuildPick(world, rng, spec);
      break;
    case Scenario::kTower:
      targets = BuildTower(cause, offset_tower, world, tower, rng, spec);
      break;
  }
  if (!targets.ok()) return targets.status();
  if (cause == Cause::kLoc || cause == Cause::kDis) {
    WW_RETURN_IF_ERROR(
        AddIntervention(cause, *targets, world, hand, rng, spec));
  }
  if (cause == Cause::kSlip) AddSlip(*targets, hand, rng, spec);
  return spec;
}

}  // namespace

absl::StatusOr<EpisodeSpec> SampleEpisode(Scenario scenario, Cause cause,
                                          bool offset_tower,
                                          const WorldOptions& world,
                                          const InterventionOptions& hand,
                                          const TowerOptions& tower, Rng& rng) {
  if (cause == Cause::kUnb && scenario != Scenario::kTower) {
    return absl::InvalidArgumentError(
        "simulator: UNB happens only in the tower scenario");
  }
  if (cause == Cause::kSlip && scenario == Scenario::kPush) {
    return absl::InvalidArgumentError(
        "simulator: SLIP happens only while the arm carries an object (pick "
        "and tower scenarios)");
  }
  if (offset_tower && (scenario != Scenario::kTower || cause != Cause::kSafe)) {
    return absl::InvalidArgumentError(
        "simulator: offset towers are safe tower episodes");
  }
  // A crowded layout may leave no room for the plan or the intervention:
  // lay the table out again.
  absl::Status last;
  for (int attempt = 0; attempt < 50; ++attempt) {
    absl::StatusOr<EpisodeSpec> spec =
        TrySample(scenario, cause, offset_tower, world, hand, tower, rng);
    if (spec.ok()) return spec;
    last = spec.status();
  }
  return last;
}

}  // namespace wentwrong::sim
