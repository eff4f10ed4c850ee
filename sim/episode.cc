// SimulateEpisode: runs one episode step by step: the person's hand, the
// arm, the tower's physics, then the sensors.
#include <algorithm>
#include <cmath>
#include <map>
#include <optional>

#include "absl/strings/ascii.h"
#include "absl/strings/str_format.h"
#include "engine/core/status_macros.h"
#include "sim/simulator.h"

namespace wentwrong::sim {
namespace {

constexpr double kStepSeconds = 0.1;

// A block of a collapsing tower on its way to the table.
struct Fall {
  int object = -1;
  Vec3d from;
  Vec3d to;
  int steps = 1;
  int done = 0;
};

class EpisodeRunner {
 public:
  EpisodeRunner(const EpisodeSpec& spec, const SimulatorOptions& options,
                uint64_t seed)
      : spec_(spec),
        options_(options),
        seed_(seed),
        rng_(seed),
        world_(spec.world),
        executor_(spec.plan, options.arm, spec.world),
        vision_(options.sensors.vision, options.world, spec.world),
        sound_(options.sensors.sound) {}

  absl::StatusOr<SimulatedEpisode> Run(const std::string& id);

 private:
  bool ReachedPhase(int action, int phase) const;
  void MaybeStartIntervention(int step);
  void MaybeSlip(int step);
  void AdvanceSlip(int step);
  void MoveHand(int step);
  void HandleRelease(const ArmEvents& events, int step);
  void MaybeSettle(const std::vector<int>& stack, int step);
  void Settle();
  void StartCollapse(int step);
  void AdvanceFalls(int step);
  void Record(int step, const ArmEvents& events, SimulatedEpisode& out);
  void RecordRawTruth(const ArmEvents& events, SimulatedEpisode& out) const;
  absl::Status Finish(const std::string& id, SimulatedEpisode& out);

  const EpisodeSpec& spec_;
  const SimulatorOptions& options_;
  const uint64_t seed_;
  Rng rng_;
  World world_;
  Executor executor_;
  VisionModel vision_;
  SoundModel sound_;
  int idle_steps_ = 0;

  // The person's hand.
  int trigger_seen_ = -1;
  bool hand_started_ = false;
  bool hand_done_ = false;
  std::vector<Vec3d> hand_path_;
  int hand_object_ = -1;
  // SLIP: the object falling out of the gripper.
  std::optional<Fall> slip_;

  // Tower physics.
  std::map<int, int> release_step_;  // object -> step it was last put down
  int collapse_at_ = -1;
  int collapse_level_ = -1;
  std::vector<int> collapse_stack_;
  std::vector<Fall> falls_;
  int cause_step_ = -1;
  int settle_at_ = -1;
  int settle_object_ = -1;
  Vec3d settle_shift_;

  int onset_step_ = -1;
  Cause happened_ = Cause::kSafe;
  int complete_step_ = -1;  // the anomaly is complete (set down, landed)
  int notice_step_ = -1;
  int end_step_ = -1;
};

bool EpisodeRunner::ReachedPhase(int action, int phase) const {
  const int a = executor_.action_index();
  if (executor_.done()) return true;
  if (executor_.phase() == 0) return false;
  return a > action || (a == action && executor_.phase() >= phase);
}

void EpisodeRunner::MaybeStartIntervention(int step) {
  const InterventionSpec& iv = spec_.intervention;
  if (iv.kind == Cause::kSafe || hand_started_ || onset_step_ >= 0) return;
  if (iv.kind == Cause::kSlip) {
    MaybeSlip(step);
    return;
  }
  if (trigger_seen_ < 0 && ReachedPhase(iv.trigger_action, iv.trigger_phase)) {
    trigger_seen_ = step;
  }
  const bool due = trigger_seen_ >= 0 && step - trigger_seen_ >= iv.delay_steps;
  const bool deadline = iv.deadline_action >= 0 &&
                        ReachedPhase(iv.deadline_action, iv.deadline_phase);
  const int i = world_.Find(iv.object);
  if (i < 0 || world_.objects[i].held || !(due || deadline)) return;
  ObjectState& o = world_.objects[i];
  o.handled = true;
  o.on.clear();
  hand_object_ = i;
  hand_started_ = true;
  hand_path_ = {o.pos + Vec3d{0, 0, iv.lift_m}};
  if (iv.kind == Cause::kLoc) {
    hand_path_.push_back(iv.destination + Vec3d{0, 0, iv.lift_m});
  }
  hand_path_.push_back(iv.destination);
  onset_step_ = step;
  happened_ = iv.kind;
}

// The carried object leaves the gripper: the fingers close on nothing and
// the force drops (Executor::UpdateFingers), the object falls below.
void EpisodeRunner::MaybeSlip(int step) {
  const InterventionSpec& iv = spec_.intervention;
  if (trigger_seen_ < 0 && ReachedPhase(iv.trigger_action, iv.trigger_phase)) {
    trigger_seen_ = step;
  }
  const bool due = trigger_seen_ >= 0 && step - trigger_seen_ >= iv.delay_steps;
  const bool deadline = ReachedPhase(iv.deadline_action, iv.deadline_phase);
  const int i = world_.Find(iv.object);
  if (i < 0 || world_.held != i || !(due || deadline)) return;
  const InterventionOptions& h = options_.intervention;
  ObjectState& o = world_.objects[i];
  o.held = false;
  o.on.clear();
  o.falling = true;
  world_.held = -1;
  Fall f;
  f.object = i;
  f.from = o.pos;
  f.to = {o.pos.x + rng_.Normal(0.0, h.slip_scatter_m),
          o.pos.y + rng_.Normal(0.0, h.slip_scatter_m), o.spec.size.z / 2.0};
  f.steps = rng_.UniformInt(h.slip_fall_min_steps, h.slip_fall_max_steps);
  slip_ = f;
  onset_step_ = step;
  happened_ = Cause::kSlip;
}

void EpisodeRunner::AdvanceSlip(int step) {
  if (!slip_.has_value() || slip_->done >= slip_->steps) return;
  Fall& f = *slip_;
  ObjectState& o = world_.objects[f.object];
  ++f.done;
  const double u = static_cast<double>(f.done) / f.steps;
  o.pos = f.from + u * (f.to - f.from);
  o.pos.z = f.from.z + u * u * (f.to.z - f.from.z);  // accelerating
  if (f.done < f.steps) return;
  o.falling = false;
  double surface = 0.0;
  const int below =
      SurfaceBelow(world_, o.pos.x, o.pos.y, 1.0, f.object, &surface);
  o.pos.z = surface + o.spec.size.z / 2.0;
  o.on = below < 0 ? std::string() : world_.objects[below].spec.id;
  if (!OnTable(options_.world, o.pos)) o.present = false;  // off the table
  sound_.AddDrop(rng_.UniformInt(1, 2));
  complete_step_ = step;
}

void EpisodeRunner::MoveHand(int step) {
  if (!hand_started_ || hand_done_) return;
  ObjectState& o = world_.objects[hand_object_];
  double budget = spec_.intervention.speed_m_per_s * kStepSeconds;
  while (budget > 0.0 && !hand_path_.empty()) {
    const Vec3d d = hand_path_.front() - o.pos;
    const double len = Norm(d);
    if (len <= budget) {
      o.pos = hand_path_.front();
      hand_path_.erase(hand_path_.begin());
      budget -= len;
    } else {
      o.pos = o.pos + (budget / len) * d;
      budget = 0.0;
    }
  }
  if (spec_.intervention.kind == Cause::kDis) {
    if (!InView(options_.world, o.pos) || hand_path_.empty()) {
      o.present = false;
      o.handled = false;
      hand_done_ = true;
    }
  } else if (hand_path_.empty()) {
    double surface = 0.0;
    const int below = SurfaceBelow(world_, o.pos.x, o.pos.y, o.BottomZ(),
                                   hand_object_, &surface);
    o.pos.z = surface + o.spec.size.z / 2.0;
    o.on = below < 0 ? std::string() : world_.objects[below].spec.id;
    o.handled = false;
    hand_done_ = true;
    if (spec_.intervention.drop_sound) sound_.AddDrop(rng_.UniformInt(1, 3));
  }
  if (hand_done_) complete_step_ = step;
}

void EpisodeRunner::HandleRelease(const ArmEvents& events, int step) {
  if (events.released < 0) return;
  const TowerOptions& t = options_.tower;
  release_step_[events.released] = step;
  if (events.drop_height_m > 0.015) {
    sound_.AddDrop(rng_.UniformInt(1, 3));  // it fell the rest of the way
  } else if (rng_.Bernoulli(t.hard_set_down_prob)) {
    sound_.AddDrop(rng_.UniformInt(1, 2));  // set down hard
  }
  if (events.released_on < 0 || collapse_at_ >= 0 || onset_step_ >= 0) return;
  const std::vector<int> stack = StackBelow(world_, events.released);
  const int level = LowestFailingLevel(StackLevels(world_, stack));
  if (level < 0) {
    MaybeSettle(stack, step);
    return;
  }
  collapse_stack_ = stack;
  collapse_level_ = level;
  collapse_at_ = step + rng_.UniformInt(t.collapse_min_delay_steps,
                                        t.collapse_max_delay_steps);
  // The placement of the block standing on the failing support put the
  // load off centre.
  cause_step_ = release_step_[stack[level + 1]];
}

// The top block of a finished off-centre tower may slide a little further
// out and click as the tower settles, without falling.
void EpisodeRunner::MaybeSettle(const std::vector<int>& stack, int step) {
  const TowerOptions& t = options_.tower;
  if (stack.size() < 3) return;
  const ObjectState& top = world_.objects[stack.back()];
  const ObjectState& below = world_.objects[stack[stack.size() - 2]];
  Vec3d out = top.pos - below.pos;
  out.z = 0.0;
  const double offset = NormXy(out);
  if (offset < t.settle_min_offset_m || !rng_.Bernoulli(t.settle_prob)) return;
  settle_object_ = stack.back();
  settle_shift_ = (rng_.Uniform(t.settle_min_m, t.settle_max_m) / offset) * out;
  settle_at_ = step + rng_.UniformInt(t.settle_min_delay_steps,
                                      t.settle_max_delay_steps);
}

void EpisodeRunner::Settle() {
  ObjectState& o = world_.objects[settle_object_];
  if (o.held || o.handled || o.on.empty()) return;
  const Vec3d before = o.pos;
  o.pos = o.pos + settle_shift_;
  const std::vector<int> stack = StackBelow(world_, settle_object_);
  if (LowestFailingLevel(StackLevels(world_, stack)) >= 0) {
    o.pos = before;  // that far it would fall: it stays
    return;
  }
  if (rng_.Bernoulli(options_.tower.settle_sound_prob)) sound_.AddDrop(1);
}

void EpisodeRunner::StartCollapse(int step) {
  const TowerOptions& t = options_.tower;
  const ObjectState& support = world_.objects[collapse_stack_[collapse_level_]];
  Vec3d com;
  double mass = 0.0;
  for (size_t j = collapse_level_ + 1; j < collapse_stack_.size(); ++j) {
    const ObjectState& o = world_.objects[collapse_stack_[j]];
    com = com + o.spec.mass_kg * o.pos;
    mass += o.spec.mass_kg;
  }
  com = (1.0 / mass) * com;
  Vec3d lean = com - support.pos;
  lean.z = 0.0;
  const double n = NormXy(lean);
  lean = n > 1e-9 ? (1.0 / n) * lean : Vec3d{1, 0, 0};
  const Vec3d across{-lean.y, lean.x, 0.0};
  for (size_t j = collapse_level_ + 1; j < collapse_stack_.size(); ++j) {
    const int i = collapse_stack_[j];
    ObjectState& o = world_.objects[i];
    const double reach = rng_.Uniform(t.scatter_min_m, t.scatter_max_m) +
                         0.05 * (j - collapse_level_ - 1);
    Fall f;
    f.object = i;
    f.from = o.pos;
    f.to = support.pos + reach * lean +
           rng_.Normal(0.0, t.scatter_lateral_m) * across;
    f.to.z = o.spec.size.z / 2.0;
    f.steps = rng_.UniformInt(t.fall_min_steps, t.fall_max_steps);
    o.on.clear();
    o.falling = true;
    falls_.push_back(f);
  }
  if (rng_.Bernoulli(t.base_slide_prob)) {
    ObjectState& base = world_.objects[collapse_stack_[collapse_level_]];
    base.pos.x += rng_.Normal(0.0, t.base_slide_m);
    base.pos.y += rng_.Normal(0.0, t.base_slide_m);
  }
  world_.clutter_center = support.pos;  // cluttered once blocks land
  sound_.AddDrop(
      rng_.UniformInt(t.collapse_sound_min_steps, t.collapse_sound_max_steps));
  onset_step_ = step;
  happened_ = Cause::kUnb;
}

void EpisodeRunner::AdvanceFalls(int step) {
  const TowerOptions& t = options_.tower;
  bool falling = false;
  for (Fall& f : falls_) {
    if (f.done >= f.steps) continue;
    ++f.done;
    ObjectState& o = world_.objects[f.object];
    const double u = static_cast<double>(f.done) / f.steps;
    o.pos = f.from + u * (f.to - f.from);
    o.pos.z = f.from.z + u * u * (f.to.z - f.from.z);  // accelerating
    if (f.done < f.steps) {
      falling = true;
      continue;
    }
    o.falling = false;
    world_.clutter = true;
    double surface = 0.0;
    SurfaceBelow(world_, o.pos.x, o.pos.y, 1.0, f.object, &surface);
    o.pos.z = surface + o.spec.size.z / 2.0;
    if (!OnTable(options_.world, o.pos)) {
      o.present = false;  // fell off the table
    } else if (rng_.Bernoulli(t.hide_prob)) {
      o.hidden_steps = rng_.UniformInt(t.hide_min_steps, t.hide_max_steps);
    }
    sound_.AddDrop(rng_.UniformInt(1, 2));
  }
  if (!falling && !falls_.empty() && complete_step_ < 0) {
    complete_step_ = step;
  }
}

void EpisodeRunner::Record(int step, const ArmEvents& events,
                           SimulatedEpisode& out) {
  v1::EpisodeStep& s = out.episode.steps.emplace_back();
  v1::Observation* obs = s.mutable_observation();
  obs->set_t(step / 10.0);  // 10 Hz
  v1::ManipulationObservation* m = obs->mutable_manipulation();
  ReadProprioception(options_.sensors.proprio, world_, rng_, m);
  m->set_sound(sound_.Classify(events.moved_m, events.fingers_moving, rng_));
  vision_.Observe(world_, rng_, m);
  *m->mutable_action() = executor_.State();
  s.set_label(CauseName(
      onset_step_ >= 0 && step >= onset_step_ ? happened_ : Cause::kSafe));
  out.gripper.push_back(world_.gripper);
  std::vector<bool>& present = out.present.emplace_back();
  std::vector<bool>& occluded = out.occluded.emplace_back();
  for (size_t i = 0; i < world_.objects.size(); ++i) {
    present.push_back(world_.objects[i].present);
    occluded.push_back(vision_.Occluded(world_, static_cast<int>(i)));
  }
  RecordRawTruth(events, out);
}

// After the sensors have read the step: only reads what they drew.
void EpisodeRunner::RecordRawTruth(const ArmEvents& events,
                                   SimulatedEpisode& out) const {
  RawStepTruth& r = out.raw_truth.emplace_back();
  r.gripper = world_.gripper;
  r.finger = world_.finger;
  r.force_n = world_.grip_force_n;
  r.laser_m = LaserDistance(world_);
  r.ego_effort =
      EgoEffort(options_.sensors.sound, events.moved_m, events.fingers_moving);
  r.drop_impacts = sound_.last_impacts();
  r.clutter = world_.clutter;
  r.clutter_center = world_.clutter_center;
  r.detections = vision_.detections();
}

absl::Status EpisodeRunner::Finish(const std::string& id,
                                   SimulatedEpisode& out) {
  if (happened_ != spec_.cause) {
    return absl::InternalError(absl::StrFormat(
        "simulator: episode %s was meant to be %s but %s happened (%s)", id,
        CauseName(spec_.cause), CauseName(happened_), spec_.note));
  }
  v1::EpisodeInfo& info = out.episode.info;
  info.set_id(id);
  info.set_scenario(ScenarioName(spec_.scenario));
  info.set_cause(CauseName(happened_));
  info.set_steps(out.episode.steps.size());
  std::string note = spec_.note;
  if (onset_step_ >= 0) {
    info.set_onset_step(onset_step_);
    info.set_onset_t(out.episode.steps[onset_step_].observation().t());
    note += absl::StrFormat("; onset at %.1f s", info.onset_t());
  }
  if (happened_ == Cause::kUnb) {
    info.set_cause_step(cause_step_);
    note += absl::StrFormat(" (cause: placement at %.1f s)",
                            cause_step_ * kStepSeconds);
    out.collapse_step = onset_step_;
  }
  info.set_note(note);
  out.intervened_object = spec_.intervention.object;
  return absl::OkStatus();
}

absl::StatusOr<SimulatedEpisode> EpisodeRunner::Run(const std::string& id) {
  const EpisodeOptions& e = options_.episode;
  const Vec3d home{options_.world.home_x, options_.world.home_y,
                   options_.world.home_z};
  idle_steps_ = rng_.UniformInt(e.idle_min_steps, e.idle_max_steps);
  SimulatedEpisode out;
  out.seed = seed_;
  for (int step = 0; step < e.max_steps; ++step) {
    for (ObjectState& o : world_.objects) {
      if (o.hidden_steps > 0) --o.hidden_steps;
    }
    MaybeStartIntervention(step);
    ArmEvents events;
    if (step >= idle_steps_) events = executor_.Step(world_, rng_);
    MoveHand(step);
    AdvanceSlip(step);
    HandleRelease(events, step);
    if (step == collapse_at_) StartCollapse(step);
    if (step == settle_at_) Settle();
    AdvanceFalls(step);
    if (complete_step_ >= 0 && notice_step_ < 0) {
      notice_step_ = complete_step_ +
                     rng_.UniformInt(e.notice_min_steps, e.notice_max_steps);
    }
    if (step == notice_step_) executor_.Abort(home);
    Record(step, events, out);
    const bool pending =
        collapse_at_ > step ||
        (onset_step_ >= 0 && (notice_step_ < 0 || step < notice_step_));
    if (executor_.done() && !pending) {
      if (end_step_ < 0) {
        end_step_ = step + rng_.UniformInt(e.end_min_steps, e.end_max_steps);
      }
      if (step >= end_step_) break;
    }
  }
  WW_RETURN_IF_ERROR(Finish(id, out));
  return out;
}

}  // namespace

absl::StatusOr<SimulatedEpisode> SimulateEpisode(
    const EpisodeSpec& spec, const SimulatorOptions& options, uint64_t seed,
    const std::string& id) {
  EpisodeRunner runner(spec, options, seed);
  return runner.Run(id);
}

}  // namespace wentwrong::sim
