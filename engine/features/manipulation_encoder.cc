// "manipulation/v1": the paper's fused modalities as a fixed vector
// (docs/features.md lists and explains every feature).
#include <array>
#include <cmath>
#include <iterator>
#include <string>
#include <utility>
#include <vector>

#include "absl/container/flat_hash_map.h"
#include "absl/strings/str_cat.h"
#include "engine/core/quote.h"
#include "engine/core/status_macros.h"
#include "engine/data/dataset.h"
#include "engine/features/layouts.h"

namespace wentwrong::features_internal {
namespace {

using Kind = v1::FeatureSpec::Kind;
constexpr Kind kCont = v1::FeatureSpec::KIND_CONTINUOUS;
constexpr Kind kInd = v1::FeatureSpec::KIND_INDICATOR;

struct Def {
  const char* name;
  Kind kind;
  const char* group;
};

// The layout; the enum below must follow it line by line.
constexpr Def kDefs[] = {
    {"laser_distance", kCont, ""},
    {"finger_position", kCont, ""},
    {"gripper_force", kCont, ""},
    {"gripper=open", kInd, "gripper"},
    {"gripper=closed", kInd, "gripper"},
    {"gripper=unknown", kInd, "gripper"},
    {"sound=none", kInd, "sound"},
    {"sound=drop", kInd, "sound"},
    {"sound=ego_noise", kInd, "sound"},
    {"action=none", kInd, "action"},
    {"action=move_towards_object", kInd, "action"},
    {"action=move_to_location", kInd, "action"},
    {"action=pick_up", kInd, "action"},
    {"action=put_down", kInd, "action"},
    {"action=put_down_on", kInd, "action"},
    {"action=push", kInd, "action"},
    {"phase=none", kInd, "phase"},
    {"phase=1", kInd, "phase"},
    {"phase=2", kInd, "phase"},
    {"phase=3", kInd, "phase"},
    {"phase=4", kInd, "phase"},
    {"phase=5", kInd, "phase"},
    {"phase=6", kInd, "phase"},
    {"target.existence=yes", kInd, "target.existence"},
    {"target.existence=no", kInd, "target.existence"},
    {"target.existence=unknown", kInd, "target.existence"},
    {"target.existence=none", kInd, "target.existence"},
    {"target.displacement_since_seen", kCont, ""},
    {"target.displacement_since_start", kCont, ""},
    {"target.height_change", kCont, ""},
    {"target.offset", kCont, ""},
    {"support.existence=yes", kInd, "support.existence"},
    {"support.existence=no", kInd, "support.existence"},
    {"support.existence=unknown", kInd, "support.existence"},
    {"support.existence=none", kInd, "support.existence"},
    {"support.displacement_since_seen", kCont, ""},
    {"support.displacement_since_start", kCont, ""},
    {"support.offset", kCont, ""},
    {"others.count_yes", kCont, ""},
    {"others.count_no", kCont, ""},
    {"others.count_unknown", kCont, ""},
    {"others.max_displacement_since_seen", kCont, ""},
    {"others.max_displacement_since_start", kCont, ""},
    {"others.missing=no", kInd, "others.missing"},
    {"others.missing=yes", kInd, "others.missing"},
};

// clang-format off
enum Index : int {
  kLaser, kFinger, kForce,
  kGripperOpen, kGripperClosed, kGripperUnknown,
  kSoundNone, kSoundDrop, kSoundEgo,
  kActionNone,  // then one per ActionType 1..6
  kPhaseNone = kActionNone + 7,  // then phase 1..6
  kTargetYes = kPhaseNone + 7, kTargetNo, kTargetUnknown, kTargetNone,
  kTargetDispSeen, kTargetDispStart, kTargetHeight, kTargetOffset,
  kSupportYes, kSupportNo, kSupportUnknown, kSupportNone,
  kSupportDispSeen, kSupportDispStart, kSupportOffset,
  kOthersYes, kOthersNo, kOthersUnknown, kOthersMaxDispSeen,
  kOthersMaxDispStart, kOthersMissingNo, kOthersMissingYes,
  kNumFeatures
};
// clang-format on
static_assert(std::size(kDefs) == kNumFeatures);

using Raw = std::array<double, kNumFeatures>;

class ManipulationEncoder;

// What the episode has shown of one object so far.
struct Track {
  bool seen = false;              // observed with existence YES at some step
  std::array<double, 3> first{};  // position when first seen
  std::array<double, 3> last{};   // position when last seen
  int stamp = -1;                 // last step the object was in the beliefs
  v1::Existence existence = v1::EXISTENCE_UNKNOWN;  // at `stamp`
  double since_seen = 0, since_start = 0, height_change = 0, offset = 0;
};

double Distance(const std::array<double, 3>& a,
                const std::array<double, 3>& b) {
  const double dx = a[0] - b[0], dy = a[1] - b[1], dz = a[2] - b[2];
  return std::sqrt(dx * dx + dy * dy + dz * dz);
}

absl::Status Bad(absl::string_view field, absl::string_view what) {
  return absl::InvalidArgumentError(
      absl::StrCat("observation.manipulation.", field, " ", what));
}

absl::Status Finite(double v, absl::string_view field) {
  if (std::isfinite(v)) return absl::OkStatus();
  return Bad(field, absl::StrCat("is ", v, "; it must be finite"));
}

// Object i of `m`: an id of its own and finite coordinates. Builds field
// names only on failure (this runs for every object of every step).
absl::Status CheckObject(const v1::ManipulationObservation& m, int i) {
  const v1::ObjectBelief& o = m.objects(i);
  if (o.id().empty()) return Bad(absl::StrCat("objects[", i, "]"), "has no id");
  const double values[] = {o.position().x(), o.position().y(), o.position().z(),
                           o.offset().x(),   o.offset().y(),   o.offset().z()};
  constexpr const char* kNames[] = {"position.x", "position.y", "position.z",
                                    "offset.x",   "offset.y",   "offset.z"};
  for (int k = 0; k < 6; ++k) {
    if (!std::isfinite(values[k])) {
      return Finite(values[k], absl::StrCat("objects[", i, "].", kNames[k]));
    }
  }
  for (int j = 0; j < i; ++j) {
    if (m.objects(j).id() == o.id()) {
      return Bad(absl::StrCat("objects[", i, "]"),
                 absl::StrCat("repeats the id ", QuoteClient(o.id())));
    }
  }
  return absl::OkStatus();
}

// Everything Encode needs to hold before it changes any state.
absl::Status CheckObservation(const v1::ManipulationObservation& m) {
  WW_RETURN_IF_ERROR(Finite(m.laser_distance_m(), "laser_distance_m"));
  WW_RETURN_IF_ERROR(Finite(m.finger_position(), "finger_position"));
  WW_RETURN_IF_ERROR(Finite(m.gripper_force(), "gripper_force"));
  if (!v1::ActionType_IsValid(m.action().type())) {
    return Bad("action.type", "is not a known action");
  }
  if (m.action().phase() > kMaxActionPhase) {
    return Bad("action.phase",
               absl::StrCat("is ", m.action().phase(), "; phases are 0..",
                            kMaxActionPhase));
  }
  for (int i = 0; i < m.objects_size(); ++i) {
    WW_RETURN_IF_ERROR(CheckObject(m, i));
  }
  return absl::OkStatus();
}

class ManipulationState final : public EncoderState {
 public:
  explicit ManipulationState(const ManipulationEncoder& encoder)
      : encoder_(encoder) {}
  absl::Status Encode(const v1::Observation& observation, float* out) override;

 private:
  void EncodeGlobal(const v1::ManipulationObservation& m, Raw& raw) const;
  void UpdateTracks(const v1::ManipulationObservation& m);
  int Find(const std::string& id) const;
  // Writes the four existence indicators at `yes` and the role's values.
  void EncodeRole(const std::string& id, int index, int yes, Raw& raw) const;
  void EncodeOthers(int target, int support, Raw& raw) const;

  const ManipulationEncoder& encoder_;
  absl::flat_hash_map<std::string, int> index_;  // object id -> tracks_
  std::vector<Track> tracks_;
  int step_ = 0;
  double last_t_ = 0;
};

class ManipulationEncoder final : public FeatureEncoder {
 public:
  explicit ManipulationEncoder(v1::FeatureSchema schema)
      : schema_(std::move(schema)) {
    for (int i = 0; i < kNumFeatures; ++i) {
      const v1::FeatureSpec& spec = schema_.features(i);
      const bool cont = spec.kind() == kCont;
      mean_[i] = cont ? spec.mean() : 0.0;
      inverse_scale_[i] = cont ? 1.0 / spec.scale() : 1.0;
    }
  }
  int size() const override { return kNumFeatures; }
  const v1::FeatureSchema& schema() const override { return schema_; }
  std::unique_ptr<EncoderState> NewState() const override {
    return std::make_unique<ManipulationState>(*this);
  }
  void Scale(const Raw& raw, float* out) const {
    for (int i = 0; i < kNumFeatures; ++i) {
      out[i] = static_cast<float>((raw[i] - mean_[i]) * inverse_scale_[i]);
    }
  }

 private:
  const v1::FeatureSchema schema_;
  std::array<double, kNumFeatures> mean_{};
  std::array<double, kNumFeatures> inverse_scale_{};
};

absl::Status ManipulationState::Encode(const v1::Observation& observation,
                                       float* out) {
  if (!observation.has_manipulation()) {
    return absl::InvalidArgumentError(
        "observation.manipulation is missing (the model's encoder is "
        "manipulation/v1)");
  }
  if (!std::isfinite(observation.t()) ||
      (step_ > 0 && !(observation.t() > last_t_))) {
    return absl::InvalidArgumentError(absl::StrCat(
        "observation.t ", observation.t(),
        " must be finite and after the previous step's ", last_t_));
  }
  const v1::ManipulationObservation& m = observation.manipulation();
  WW_RETURN_IF_ERROR(CheckObservation(m));
  Raw raw{};
  EncodeGlobal(m, raw);
  UpdateTracks(m);
  const int target = Find(m.action().target());
  const int support = Find(m.action().support());
  EncodeRole(m.action().target(), target, kTargetYes, raw);
  EncodeRole(m.action().support(), support, kSupportYes, raw);
  EncodeOthers(target, support, raw);
  encoder_.Scale(raw, out);
  last_t_ = observation.t();
  ++step_;
  return absl::OkStatus();
}

void ManipulationState::EncodeGlobal(const v1::ManipulationObservation& m,
                                     Raw& raw) const {
  raw[kLaser] = m.laser_distance_m();
  raw[kFinger] = m.finger_position();
  raw[kForce] = m.gripper_force();
  switch (m.gripper()) {
    case v1::GRIPPER_STATE_OPEN:
      raw[kGripperOpen] = 1;
      break;
    case v1::GRIPPER_STATE_CLOSED:
      raw[kGripperClosed] = 1;
      break;
    default:
      raw[kGripperUnknown] = 1;
  }
  switch (m.sound()) {
    case v1::SOUND_CLASS_DROP:
      raw[kSoundDrop] = 1;
      break;
    case v1::SOUND_CLASS_EGO_NOISE:
      raw[kSoundEgo] = 1;
      break;
    default:
      raw[kSoundNone] = 1;  // no sound, or no verdict
  }
  raw[kActionNone + static_cast<int>(m.action().type())] = 1;
  raw[kPhaseNone + m.action().phase()] = 1;
}

void ManipulationState::UpdateTracks(const v1::ManipulationObservation& m) {
  for (const v1::ObjectBelief& o : m.objects()) {
    const auto [it, inserted] =
        index_.try_emplace(o.id(), static_cast<int>(tracks_.size()));
    if (inserted) tracks_.emplace_back();
    Track& track = tracks_[it->second];
    const std::array<double, 3> p = {o.position().x(), o.position().y(),
                                     o.position().z()};
    track.existence = o.existence() == v1::EXISTENCE_UNSPECIFIED
                          ? v1::EXISTENCE_UNKNOWN
                          : o.existence();
    // The position of an object believed gone means nothing (a world model
    // may keep the last one or zero it): no displacement then.
    const bool placed = track.seen && track.existence != v1::EXISTENCE_NO;
    track.since_seen = placed ? Distance(p, track.last) : 0.0;
    track.since_start = placed ? Distance(p, track.first) : 0.0;
    track.height_change = placed ? p[2] - track.first[2] : 0.0;
    const std::array<double, 3> zero{};
    track.offset =
        Distance({o.offset().x(), o.offset().y(), o.offset().z()}, zero);
    track.stamp = step_;
    if (track.existence == v1::EXISTENCE_YES) {
      if (!track.seen) track.first = p;
      track.seen = true;
      track.last = p;
    }
  }
}

int ManipulationState::Find(const std::string& id) const {
  if (id.empty()) return -1;
  const auto it = index_.find(id);
  if (it == index_.end() || tracks_[it->second].stamp != step_) return -1;
  return it->second;
}

void ManipulationState::EncodeRole(const std::string& id, int index, int yes,
                                   Raw& raw) const {
  // yes, no, unknown, none; then since_seen, since_start, [height], offset.
  if (id.empty()) {
    raw[yes + 3] = 1;
    return;
  }
  if (index < 0) {  // named by the action but not among the beliefs
    raw[yes + 1] = 1;
    return;
  }
  const Track& t = tracks_[index];
  raw[yes + (t.existence == v1::EXISTENCE_YES  ? 0
             : t.existence == v1::EXISTENCE_NO ? 1
                                               : 2)] = 1;
  raw[yes + 4] = t.since_seen;
  raw[yes + 5] = t.since_start;
  if (yes == kTargetYes) {
    raw[kTargetHeight] = t.height_change;
    raw[kTargetOffset] = t.offset;
  } else {
    raw[kSupportOffset] = t.offset;
  }
}

void ManipulationState::EncodeOthers(int target, int support, Raw& raw) const {
  bool missing = false;
  for (int i = 0; i < static_cast<int>(tracks_.size()); ++i) {
    if (i == target || i == support) continue;
    const Track& t = tracks_[i];
    if (t.stamp != step_) {  // not among this step's beliefs
      if (t.seen) {
        raw[kOthersNo] += 1;
        missing = true;
      }
      continue;
    }
    switch (t.existence) {
      case v1::EXISTENCE_YES:
        raw[kOthersYes] += 1;
        break;
      case v1::EXISTENCE_NO:
        raw[kOthersNo] += 1;
        missing |= t.seen;
        break;
      default:
        raw[kOthersUnknown] += 1;
    }
    raw[kOthersMaxDispSeen] = std::max(raw[kOthersMaxDispSeen], t.since_seen);
    raw[kOthersMaxDispStart] =
        std::max(raw[kOthersMaxDispStart], t.since_start);
  }
  raw[missing ? kOthersMissingYes : kOthersMissingNo] = 1;
}

}  // namespace

std::vector<v1::FeatureSpec> ManipulationFeatures() {
  std::vector<v1::FeatureSpec> specs(kNumFeatures);
  for (int i = 0; i < kNumFeatures; ++i) {
    specs[i].set_name(kDefs[i].name);
    specs[i].set_kind(kDefs[i].kind);
    specs[i].set_group(kDefs[i].group);
    specs[i].set_scale(1.0);
  }
  return specs;
}

absl::StatusOr<std::unique_ptr<FeatureEncoder>> NewManipulationEncoder(
    const v1::FeatureSchema& schema) {
  if (schema.features_size() != kNumFeatures) {
    return absl::InvalidArgumentError(
        absl::StrCat("schema has ", schema.features_size(), " features but ",
                     kManipulationEncoder, " produces ", kNumFeatures,
                     " (a model made with another encoder version?)"));
  }
  for (int i = 0; i < kNumFeatures; ++i) {
    const v1::FeatureSpec& spec = schema.features(i);
    if (spec.name() != kDefs[i].name || spec.kind() != kDefs[i].kind ||
        spec.group() != kDefs[i].group) {
      return absl::InvalidArgumentError(absl::StrCat(
          "schema feature ", i, " is \"", spec.name(), "\" (kind ",
          v1::FeatureSpec::Kind_Name(spec.kind()), ", group \"", spec.group(),
          "\") but ", kManipulationEncoder, " produces \"", kDefs[i].name,
          "\" (kind ", v1::FeatureSpec::Kind_Name(kDefs[i].kind), ", group \"",
          kDefs[i].group, "\"); a model made with another encoder version?"));
    }
    if (spec.kind() == kCont) WW_RETURN_IF_ERROR(CheckScaling(spec, i));
  }
  return std::unique_ptr<FeatureEncoder>(
      std::make_unique<ManipulationEncoder>(schema));
}

}  // namespace wentwrong::features_internal
