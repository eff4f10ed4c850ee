// Recording: the symptoms of the fused stream, step by step.
#include "engine/evidence/evidence.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <utility>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "engine/evidence/evidence_state.h"

namespace wentwrong::evidence {
namespace {

// Readings of one steady position: this many within the tolerance.
constexpr int kSteadyReadings = 3;
// Readings of a placed object on its support that measure its offset.
constexpr int kPlacementReadings = 3;
// Placements measured at once (a tower has two).
constexpr size_t kMaxPendingPlacements = 8;
// Release phase of put-down and put-down-on; lifting phase of pick-up;
// pushing phase of push (docs/simulator.md).
constexpr uint32_t kReleasePhase = 4;
constexpr uint32_t kGraspPhase = 4;    // pick-up
constexpr uint32_t kDescentPhase = 3;  // put-down-on, push
// Readings of a new existence value before it counts (vision misses an
// object for a step or two now and then).
constexpr int kExistenceReadings = 3;
constexpr uint32_t kLiftPhase = 5;
constexpr uint32_t kPushPhase = 4;

double Distance(const Point& a, const Point& b) {
  const double dx = a[0] - b[0], dy = a[1] - b[1], dz = a[2] - b[2];
  return std::sqrt(dx * dx + dy * dy + dz * dz);
}

Point ToPoint(const v1::Vec3& v) { return {v.x(), v.y(), v.z()}; }

// Whether the arm handles the object: grasps or holds it (pick-up from
// its grasping phase, put-down, put-down-on), puts something down on it
// (put-down-on from its descent) or pushes it (push from its pushing
// phase).
// Heading for an object (moving towards it, approaching it) does not
// touch it.
bool Touches(const v1::ActionState& action, const std::string& id) {
  if (id.empty()) return false;
  const uint32_t phase = action.phase();
  switch (action.type()) {
    case v1::ACTION_TYPE_PICK_UP:
      return action.target() == id && phase >= kGraspPhase;
    case v1::ACTION_TYPE_PUT_DOWN:
      return action.target() == id;
    case v1::ACTION_TYPE_PUT_DOWN_ON:
      return action.target() == id ||
             (action.support() == id && phase >= kDescentPhase);
    case v1::ACTION_TYPE_PUSH:
      return action.target() == id && phase >= kPushPhase;
    default:
      return false;
  }
}

// " while pick_up acted on it", " while push was heading for it",
// " while no action touched it".
std::string Involvement(const v1::ActionState& action, const std::string& id) {
  const std::string name = ActionName(action.type());
  if (Touches(action, id)) {
    return action.target() == id
               ? absl::StrCat(" while ", name, " acted on it")
               : absl::StrCat(" while ", name, " put something on it");
  }
  if (action.type() != v1::ACTION_TYPE_UNSPECIFIED &&
      (action.target() == id || action.support() == id)) {
    return absl::StrCat(" while ", name, " was heading for it");
  }
  return " while no action touched it";
}

Symptom MakeSymptom(v1::Evidence::Kind kind, uint32_t step, double t,
                    const std::string& object, double value, std::string text) {
  Symptom s;
  s.item.set_kind(kind);
  s.item.set_step(step);
  s.item.set_t(t);
  s.item.set_object(object);
  s.item.set_value(value);
  s.item.set_text(std::move(text));
  return s;
}

std::string ExistenceName(v1::Existence e) {
  return e == v1::EXISTENCE_YES ? "yes" : "no";
}

}  // namespace

std::string OneDecimal(double v) { return absl::StrFormat("%.1f", v); }

std::string ActionName(v1::ActionType type) {
  std::string name = v1::ActionType_Name(type);
  if (name.rfind("ACTION_TYPE_", 0) == 0) name = name.substr(12);
  for (char& c : name) c = static_cast<char>(std::tolower(c));
  return name.empty() ? "an action" : name;
}

uint64_t RecorderState::Add(Symptom symptom) {
  if (symptoms.size() >= std::max<size_t>(options.max_symptoms, 1)) {
    auto victim =
        std::find_if(symptoms.begin(), symptoms.end(), [](const Symptom& s) {
          return s.item.kind() != v1::Evidence::KIND_PLACEMENT;
        });
    symptoms.erase(victim == symptoms.end() ? symptoms.begin() : victim);
  }
  symptom.id = next_id++;
  symptoms.push_back(std::move(symptom));
  return symptoms.back().id;
}

Symptom* RecorderState::Find(uint64_t id) {
  auto it = std::lower_bound(
      symptoms.begin(), symptoms.end(), id,
      [](const Symptom& s, uint64_t wanted) { return s.id < wanted; });
  return it != symptoms.end() && it->id == id ? &*it : nullptr;
}

double RecorderState::TimeOf(int step) const {
  if (!any_step) return 0;
  const uint32_t s = static_cast<uint32_t>(std::max(step, 0));
  // The nearest kept steps at or before and at or after `s`.
  uint32_t lo_step = first_step, hi_step = last_step;
  double lo_t = first_t, hi_t = last_t;
  if (s <= first_step) return first_t;
  if (s >= last_step) {
    // Past the last step: extrapolate at the episode's mean rate.
    const double rate = last_step > first_step
                            ? (last_t - first_t) / (last_step - first_step)
                            : 0.1;
    return last_t + rate * (s - last_step);
  }
  for (const Symptom& sym : symptoms) {
    const uint32_t k = sym.item.step();
    if (k <= s && k >= lo_step) {
      lo_step = k;
      lo_t = sym.item.t();
    }
    if (k >= s && k <= hi_step) {
      hi_step = k;
      hi_t = sym.item.t();
    }
  }
  if (hi_step == lo_step) return lo_t;
  return lo_t + (hi_t - lo_t) * (s - lo_step) / (hi_step - lo_step);
}

namespace {

// Existence changes and displacements of one object's belief.
void TrackObject(RecorderState& s, uint32_t step, double t,
                 const v1::ObjectBelief& o, const v1::ActionState& action) {
  auto it = s.objects.find(o.id());
  if (it == s.objects.end()) {
    if (s.objects.size() >= s.options.max_objects) return;
    it = s.objects.emplace(o.id(), ObjectTrack{}).first;
  }
  ObjectTrack& track = it->second;
  const bool touched = Touches(action, o.id());
  // Whether the arm handled the object since it was last seen where it
  // rested: a move that starts then is the robot's doing.
  if (touched && !track.moving) track.touched = true;
  const v1::Existence e = o.existence();
  if (e == v1::EXISTENCE_YES || e == v1::EXISTENCE_NO) {
    if (track.existence == v1::EXISTENCE_UNSPECIFIED) {
      track.existence = e;
    } else if (e == track.existence) {
      track.change_readings = 0;
    } else {
      // A change counts once it holds for kExistenceReadings readings; it
      // is dated by its first.
      if (track.change_readings == 0) {
        track.change_step = step;
        track.change_t = t;
        track.change_text = Involvement(action, o.id());
        track.change_touched = touched;
      }
      if (++track.change_readings >= kExistenceReadings) {
        Symptom sym = MakeSymptom(
            v1::Evidence::KIND_EXISTENCE, track.change_step, track.change_t,
            o.id(), e == v1::EXISTENCE_YES ? 1.0 : 0.0,
            absl::StrCat(o.id(), ": existence ", ExistenceName(track.existence),
                         "\u2192", ExistenceName(e), " at ",
                         OneDecimal(track.change_t), " s", track.change_text));
        sym.touched = track.change_touched;
        s.Add(std::move(sym));
        track.existence = e;
        track.change_readings = 0;
      }
    }
  }
  if (e != v1::EXISTENCE_YES) return;
  // Steady positions: runs of readings within half the displacement that
  // counts, so that sensor noise (millimetres) does not move anything.
  const Point p = ToPoint(o.position());
  const double tolerance = s.options.min_displacement_m / 2;
  if (track.has_steady && !track.moving) {
    if (Distance(p, track.steady) > tolerance) {
      track.moving = true;
      track.left_step = step;
      track.left_t = t;
    } else {
      track.touched = touched;  // seen at rest
    }
  }
  if (track.run_length > 0 && Distance(p, track.run_first) <= tolerance) {
    ++track.run_length;
    for (int k = 0; k < 3; ++k) track.run_sum[k] += p[k];
  } else {
    track.run_first = p;
    track.run_sum = p;
    track.run_length = 1;
  }
  if (track.run_length != kSteadyReadings) return;
  Point mean;
  for (int k = 0; k < 3; ++k) mean[k] = track.run_sum[k] / kSteadyReadings;
  if (track.has_steady) {
    const double moved = Distance(mean, track.steady);
    if (moved >= s.options.min_displacement_m) {
      const uint32_t at_step = track.moving ? track.left_step : step;
      const double at_t = track.moving ? track.left_t : t;
      Symptom sym = MakeSymptom(
          v1::Evidence::KIND_DISPLACEMENT, at_step, at_t, o.id(), moved,
          absl::StrCat(o.id(), " moved ", OneDecimal(moved * 100), " cm at ",
                       OneDecimal(at_t), " s",
                       track.touched ? " (the robot acted on it)" : ""));
      sym.touched = track.touched;
      s.Add(std::move(sym));
    }
  }
  track.has_steady = true;
  track.steady = mean;
  track.moving = false;
  track.touched = touched;
}

// Grasps and pushes on nothing, a held object lost.
void TrackGripper(RecorderState& s, uint32_t step, double t,
                  const v1::ManipulationObservation& m,
                  const v1::ActionState& action) {
  const double min_force = s.options.min_hold_force;
  const bool same_action =
      action.type() == s.action.type() && action.target() == s.action.target();
  const bool new_phase = !same_action || action.phase() != s.action.phase();
  const std::string& target = action.target();
  if (new_phase && same_action) {
    // Leaving a phase: what its force said.
    if (s.action.type() == v1::ACTION_TYPE_PUSH &&
        s.action.phase() == kPushPhase && s.phase_max_force < min_force) {
      s.Add(MakeSymptom(
          v1::Evidence::KIND_GRIPPER, step, t, target, s.phase_max_force,
          absl::StrCat("push of ", target, " met no resistance (force ",
                       OneDecimal(s.phase_max_force), ") by ", OneDecimal(t),
                       " s")));
    }
  }
  if (new_phase) s.phase_max_force = 0;
  s.phase_max_force = std::max(s.phase_max_force, m.gripper_force());
  if (action.type() == v1::ACTION_TYPE_PICK_UP &&
      action.phase() == kLiftPhase && new_phase &&
      m.gripper_force() < min_force) {
    s.Add(MakeSymptom(
        v1::Evidence::KIND_GRIPPER, step, t, target, m.gripper_force(),
        absl::StrCat("gripper closed on nothing at ", OneDecimal(t),
                     " s (pick_up of ", target, ")")));
  }
  if (s.gripper == v1::GRIPPER_STATE_CLOSED &&
      m.gripper() == v1::GRIPPER_STATE_CLOSED && s.force >= min_force &&
      m.gripper_force() < min_force && action.type() != v1::ACTION_TYPE_PUSH &&
      s.action.type() != v1::ACTION_TYPE_PUSH) {
    s.Add(MakeSymptom(
        v1::Evidence::KIND_GRIPPER, step, t, target, m.gripper_force(),
        absl::StrCat("gripper force lost while closed at ", OneDecimal(t),
                     " s (", OneDecimal(s.force), " to ",
                     OneDecimal(m.gripper_force()), ")")));
  }
}

// Put-down-on placements: a symptom at the release, its offset measured
// once the target is seen on its support.
void TrackPlacements(RecorderState& s, uint32_t step, double t,
                     const v1::ManipulationObservation& m,
                     const v1::ActionState& action) {
  if (action.type() == v1::ACTION_TYPE_PUT_DOWN_ON &&
      action.phase() == kReleasePhase &&
      !(s.action.type() == action.type() && s.action.phase() == kReleasePhase &&
        s.action.target() == action.target())) {
    Symptom sym = MakeSymptom(
        v1::Evidence::KIND_PLACEMENT, step, t, action.target(), 0,
        absl::StrCat(action.target(), " placed on ", action.support(), " at ",
                     OneDecimal(t), " s (offset not yet seen)"));
    sym.support = action.support();
    sym.touched = true;
    const uint64_t id = s.Add(std::move(sym));
    if (s.placements.size() >= kMaxPendingPlacements) {
      s.placements.erase(s.placements.begin());
    }
    s.placements.push_back({id, action.target(), action.support(), 0, 0});
  }
  for (auto p = s.placements.begin(); p != s.placements.end();) {
    const v1::ObjectBelief* belief = nullptr;
    for (const v1::ObjectBelief& o : m.objects()) {
      if (o.id() == p->target) belief = &o;
    }
    Symptom* sym = s.Find(p->symptom_id);
    bool done = sym == nullptr;
    if (!done && belief != nullptr &&
        belief->existence() == v1::EXISTENCE_YES) {
      if (belief->on() == p->support) {
        p->offset_sum += std::hypot(belief->offset().x(), belief->offset().y());
        ++p->readings;
        done = p->readings >= kPlacementReadings;
      } else if (p->readings == 0) {
        // Seen off its support before its offset was: it fell or was
        // taken; the offset stays unknown.
        sym->item.set_text(
            absl::StrCat(p->target, " placed on ", p->support, " at ",
                         OneDecimal(sym->item.t()), " s (off its support at ",
                         OneDecimal(t), " s before its offset was seen)"));
        done = true;
      } else {
        done = true;
      }
      if (done && p->readings > 0) {
        const double offset = p->offset_sum / p->readings;
        sym->measured = true;
        sym->item.set_value(offset);
        sym->item.set_text(absl::StrCat(
            p->target, " placed on ", p->support, " ", OneDecimal(offset * 100),
            " cm off centre at ", OneDecimal(sym->item.t()), " s"));
      }
    }
    p = done ? s.placements.erase(p) : p + 1;
  }
}

void TrackSound(RecorderState& s, uint32_t step, double t,
                const v1::ManipulationObservation& m) {
  if (m.sound() == v1::SOUND_CLASS_DROP && s.sound != v1::SOUND_CLASS_DROP) {
    s.Add(MakeSymptom(v1::Evidence::KIND_SOUND, step, t, "", 1,
                      absl::StrCat("drop sound at ", OneDecimal(t), " s")));
  }
}

// Generic data: a feature whose scaled value leaves +-feature_departure.
void TrackFeatures(RecorderState& s, uint32_t step, double t, const float* x) {
  const int n = s.schema.features_size();
  for (int i = 0; i < n; ++i) {
    const v1::FeatureSpec& spec = s.schema.features(i);
    if (spec.kind() != v1::FeatureSpec::KIND_CONTINUOUS) continue;
    const bool out = std::fabs(x[i]) > s.options.feature_departure;
    if (out && !s.departed[i]) {
      const double raw = x[i] * spec.scale() + spec.mean();
      s.Add(MakeSymptom(
          v1::Evidence::KIND_FEATURE, step, t, spec.name(), x[i],
          absl::StrCat(spec.name(), " departed to ", absl::StrFormat("%g", raw),
                       " (", OneDecimal(x[i]), " scales from its mean) at ",
                       OneDecimal(t), " s")));
    }
    s.departed[i] = out;
  }
}

}  // namespace

EvidenceRecorder::EvidenceRecorder(const v1::FeatureSchema& schema,
                                   std::vector<std::string> classes,
                                   const EvidenceOptions& options)
    : state_(std::make_unique<State>()) {
  state_->schema = schema;
  state_->classes = std::move(classes);
  state_->options = options;
  state_->generic = absl::StartsWith(schema.encoder(), "generic/");
  state_->departed.assign(schema.features_size(), false);
}

EvidenceRecorder::~EvidenceRecorder() = default;
EvidenceRecorder::EvidenceRecorder(EvidenceRecorder&&) noexcept = default;
EvidenceRecorder& EvidenceRecorder::operator=(EvidenceRecorder&&) noexcept =
    default;

void EvidenceRecorder::Observe(uint32_t step,
                               const v1::Observation& observation,
                               const float* x, const v1::ActionState& action) {
  State& s = *state_;
  const double t = observation.t();
  if (!s.any_step) {
    s.first_step = step;
    s.first_t = t;
  }
  if (observation.has_manipulation()) {
    const v1::ManipulationObservation& m = observation.manipulation();
    for (const v1::ObjectBelief& o : m.objects()) {
      TrackObject(s, step, t, o, action);
    }
    if (s.any_step) {
      TrackGripper(s, step, t, m, action);
      TrackSound(s, step, t, m);
    }
    TrackPlacements(s, step, t, m, action);
    s.sound = m.sound();
    s.gripper = m.gripper();
    s.force = m.gripper_force();
  } else if (x != nullptr && s.generic) {
    TrackFeatures(s, step, t, x);
  }
  s.action = action;
  s.any_step = true;
  s.last_step = step;
  s.last_t = t;
}

void EvidenceRecorder::Note(const v1::Evidence& item) {
  // Noted items are few (a detection, the robot's flag); keep a bounded
  // number all the same.
  if (state_->notes.size() < std::max<size_t>(state_->options.max_items, 1)) {
    state_->notes.push_back(item);
  }
}

}  // namespace wentwrong::evidence
