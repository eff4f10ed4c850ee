#include "sim/sensors.h"

#include <algorithm>
#include <cmath>

namespace wentwrong::sim {
namespace {

// Rounds to a multiple of `quantum` (a power of ten), dividing by its
// inverse so that the result prints as a short decimal.
double Round(double v, double quantum) {
  const double inverse = std::round(1.0 / quantum);
  const double r = std::round(v * inverse) / inverse;
  return r == 0.0 ? 0.0 : r;  // never -0, which JSON does not keep
}

void SetVec(Vec3d v, double quantum, v1::Vec3* out) {
  out->set_x(Round(v.x, quantum));
  out->set_y(Round(v.y, quantum));
  out->set_z(Round(v.z, quantum));
}

// Distance from p to the segment a-b.
double DistanceToSegment(Vec3d p, Vec3d a, Vec3d b) {
  const Vec3d ab = b - a;
  const double len2 = ab.x * ab.x + ab.y * ab.y + ab.z * ab.z;
  double u = 0.0;
  if (len2 > 0.0) {
    const Vec3d ap = p - a;
    u = std::clamp((ap.x * ab.x + ap.y * ab.y + ap.z * ab.z) / len2, 0.0, 1.0);
  }
  return Norm(p - (a + u * ab));
}

void SetRaw(Vec3d v, v1::Vec3* out) {
  out->set_x(v.x);
  out->set_y(v.y);
  out->set_z(v.z);
}

// Appends object `o`'s template detection at `pos`.
void AddDetection(const ObjectState& o, Vec3d pos, v1::ObjectDetections* out) {
  v1::ObjectDetection* d = out->add_detections();
  d->set_source(v1::ObjectDetection::SOURCE_TEMPLATE);
  d->set_id(o.spec.id);
  d->set_type(o.spec.type);
  SetRaw(pos, d->mutable_position());
  SetRaw(o.spec.size, d->mutable_size());
}

}  // namespace

VisionModel::VisionModel(const VisionOptions& options,
                         const WorldOptions& world_options,
                         const World& initial)
    : options_(options), world_options_(world_options) {
  for (const ObjectState& o : initial.objects) {
    Track t;
    t.pos = o.pos;
    t.existence = o.present ? v1::EXISTENCE_YES : v1::EXISTENCE_NO;
    t.on = o.on.empty() ? -1 : initial.Find(o.on);
    tracks_.push_back(t);
  }
}

bool VisionModel::Occluded(const World& world, int i) const {
  const ObjectState& o = world.objects[i];
  if (!o.present) return false;
  if (o.held) return true;
  const Vec3d g = world.gripper;
  if (NormXy(g - o.pos) < options_.occlusion_radius_m && g.z >= o.BottomZ() &&
      g.z <= o.TopZ() + options_.occlusion_height_m) {
    return true;
  }
  const Vec3d camera{world_options_.camera_x, world_options_.camera_y,
                     world_options_.camera_z};
  const Vec3d top{o.pos.x, o.pos.y, o.TopZ()};
  return DistanceToSegment(g, camera, top) < options_.line_of_sight_radius_m;
}

void VisionModel::Update(const World& world, int i, Rng& rng) {
  const ObjectState& o = world.objects[i];
  Track& t = tracks_[i];
  t.detected = false;
  if (Occluded(world, i)) {
    t.existence = v1::EXISTENCE_UNKNOWN;  // updates suspended
    return;
  }
  const bool clutter = world.clutter && NormXy(t.pos - world.clutter_center) <
                                            options_.clutter_radius_m;
  const bool visible = o.present && o.hidden_steps == 0 &&
                       InView(world_options_, o.pos) &&
                       !HiddenBehind(world, world_options_, i);
  bool detected = false;
  if (visible) {
    const double start =
        clutter ? options_.clutter_miss_start_prob : options_.miss_start_prob;
    const double cont = clutter ? options_.clutter_miss_continue_prob
                                : options_.miss_continue_prob;
    t.missing = rng.Bernoulli(t.missing ? cont : start);
    detected = !t.missing &&
               !(o.handled && rng.Bernoulli(options_.handled_miss_prob)) &&
               !(o.falling && rng.Bernoulli(options_.falling_miss_prob));
  } else {
    // A false detection: a ghost where the object was last believed.
    detected = rng.Bernoulli(clutter ? options_.clutter_false_detection_prob
                                     : options_.false_detection_prob);
  }
  if (!detected) {
    ++t.misses;
    if (t.misses >= options_.misses_to_no) t.existence = v1::EXISTENCE_NO;
    return;
  }
  double sigma = options_.position_noise_m;
  if (clutter) sigma = std::max(sigma, options_.clutter_position_noise_m);
  if (o.handled || o.falling) {
    sigma = std::max(sigma, options_.handled_position_noise_m);
  }
  t.pos = (visible ? o.pos : t.pos) + Vec3d{rng.Normal(0, sigma),
                                            rng.Normal(0, sigma),
                                            rng.Normal(0, sigma / 2.0)};
  t.existence = v1::EXISTENCE_YES;
  t.misses = 0;
  t.detected = visible;
  AddDetection(o, t.pos, &detections_);
}

// The world model extracts `on` when it sees the object: the support it
// rests on if that is believed present. Unseen objects keep their last
// relation; objects believed gone have none.
void VisionModel::UpdateRelation(const World& world, int i) {
  Track& t = tracks_[i];
  if (t.existence == v1::EXISTENCE_NO) {
    t.on = -1;
  } else if (t.detected) {
    const ObjectState& o = world.objects[i];
    const int s = o.on.empty() ? -1 : world.Find(o.on);
    t.on = s >= 0 && tracks_[s].existence != v1::EXISTENCE_NO ? s : -1;
  }
}

void VisionModel::Observe(const World& world, Rng& rng,
                          v1::ManipulationObservation* out) {
  const int n = static_cast<int>(world.objects.size());
  detections_.Clear();
  SetRaw({world_options_.camera_x, world_options_.camera_y,
          world_options_.camera_z},
         detections_.mutable_camera_position());
  for (int i = 0; i < n; ++i) Update(world, i, rng);
  for (int i = 0; i < n; ++i) UpdateRelation(world, i);
  out->clear_objects();
  for (int i = 0; i < n; ++i) {
    const ObjectState& o = world.objects[i];
    const Track& t = tracks_[i];
    v1::ObjectBelief* b = out->add_objects();
    b->set_id(o.spec.id);
    b->set_type(o.spec.type);
    b->set_existence(t.existence);
    SetVec(t.pos, options_.quantum_m, b->mutable_position());
    if (t.on >= 0) {
      b->set_on(world.objects[t.on].spec.id);
      SetVec(t.pos - tracks_[t.on].pos, options_.quantum_m,
             b->mutable_offset());
    }
  }
}

double EgoEffort(const SoundOptions& options, double gripper_moved_m,
                 bool fingers_moving) {
  if (!(gripper_moved_m > options.ego_motion_m) && !fingers_moving) return 0.0;
  constexpr double kFullEffortM = 0.02;  // per step: 0.2 m/s
  return std::clamp(0.5 + 0.5 * gripper_moved_m / kFullEffortM, 0.5, 1.0);
}

void SoundModel::AddDrop(int steps) {
  drop_steps_left_ = std::max(drop_steps_left_, steps);
  if (steps > 0 && impacts_ahead_.size() < static_cast<size_t>(steps)) {
    impacts_ahead_.resize(steps, 0);
  }
  for (int j = 0; j < steps; ++j) ++impacts_ahead_[j];
}

v1::SoundClass SoundModel::Classify(double gripper_moved_m, bool fingers_moving,
                                    Rng& rng) {
  const bool ego = gripper_moved_m > options_.ego_motion_m || fingers_moving;
  const bool drop = drop_steps_left_ > 0;
  if (drop) --drop_steps_left_;
  last_impacts_ = 0;
  if (!impacts_ahead_.empty()) {
    last_impacts_ = impacts_ahead_.front();
    impacts_ahead_.pop_front();
  }
  double p_drop = options_.quiet_as_drop;
  double p_ego = options_.quiet_as_ego;
  if (drop && ego) {
    p_drop = options_.masked_drop_as_drop;
    p_ego = options_.masked_drop_as_ego;
  } else if (drop) {
    p_drop = options_.drop_as_drop;
    p_ego = options_.drop_as_ego;
  } else if (ego) {
    p_drop = options_.ego_as_drop;
    p_ego = options_.ego_as_ego;
  }
  const double u = rng.Uniform();
  if (u < p_drop) return v1::SOUND_CLASS_DROP;
  if (u < p_drop + p_ego) return v1::SOUND_CLASS_EGO_NOISE;
  return v1::SOUND_CLASS_NO_SOUND;
}

void ReadProprioception(const ProprioOptions& options, const World& world,
                        Rng& rng, v1::ManipulationObservation* out) {
  double laser = LaserDistance(world) + rng.Normal(0, options.laser_noise_m);
  if (rng.Bernoulli(options.laser_dropout_prob)) laser = options.laser_max_m;
  out->set_laser_distance_m(
      Round(std::clamp(laser, 0.0, options.laser_max_m), 0.001));
  out->set_gripper(world.gripper_open ? v1::GRIPPER_STATE_OPEN
                                      : v1::GRIPPER_STATE_CLOSED);
  const double finger = world.finger + rng.Normal(0, options.finger_noise);
  out->set_finger_position(Round(std::clamp(finger, 0.0, 100.0), 0.1));
  double force = 100.0 * world.grip_force_n / options.force_range_n;
  force = force > 0.0 ? force + rng.Normal(0, options.force_noise)
                      : std::abs(rng.Normal(0, options.idle_force_noise));
  out->set_gripper_force(Round(std::clamp(force, 0.0, 100.0), 0.1));
}

}  // namespace wentwrong::sim
