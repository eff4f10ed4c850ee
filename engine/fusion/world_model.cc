#include "engine/fusion/world_model.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace wentwrong::fusion {
namespace {

// Rounds to a multiple of `quantum` (a power of ten) as the simulator does,
// never giving -0.
double Round(double v, double quantum) {
  const double inverse = std::round(1.0 / quantum);
  const double r = std::round(v * inverse) / inverse;
  return r == 0.0 ? 0.0 : r;
}

template <typename A, typename B>
double DistXy(const A& a, const B& b) {
  return std::hypot(a.x - b.x, a.y - b.y);
}
template <typename A, typename B>
double Dist(const A& a, const B& b) {
  return std::sqrt((a.x - b.x) * (a.x - b.x) + (a.y - b.y) * (a.y - b.y) +
                   (a.z - b.z) * (a.z - b.z));
}

}  // namespace

WorldModel::WorldModel(const WorldModelOptions& options) : options_(options) {}

// The gripper within occlusion_radius_m (horizontally) of the object and
// between its bottom and occlusion_height_m above its top, with the margin.
bool WorldModel::InOcclusionBox(const Track& t, const P& g) const {
  const double m = options_.occlusion_margin_m;
  const P& p = t.occlusion;
  const double bottom = p.z - t.size.z / 2.0;
  const double top = p.z + t.size.z / 2.0;
  return DistXy(g, p) < options_.occlusion_radius_m + m && g.z >= bottom - m &&
         g.z <= top + options_.occlusion_height_m + m;
}

// Mirrors sim VisionModel::Occluded on the believed geometry, with the
// margin for the belief being a few mm off.
bool WorldModel::Occluded(const Track& t, const P& g) const {
  if (InOcclusionBox(t, g)) return true;
  // Distance from the gripper to the segment camera-top.
  const P& p = t.occlusion;
  const P a = camera_;
  const P b{p.x, p.y, p.z + t.size.z / 2.0};
  const P ab{b.x - a.x, b.y - a.y, b.z - a.z};
  const double len2 = ab.x * ab.x + ab.y * ab.y + ab.z * ab.z;
  double u = 0.0;
  if (len2 > 0.0) {
    u = std::clamp(
        ((g.x - a.x) * ab.x + (g.y - a.y) * ab.y + (g.z - a.z) * ab.z) / len2,
        0.0, 1.0);
  }
  const P closest{a.x + u * ab.x, a.y + u * ab.y, a.z + u * ab.z};
  return Dist(g, closest) <
         options_.line_of_sight_radius_m + options_.occlusion_margin_m;
}

// Holding starts: the object nearest the gripper is the one held, and
// follows it; holding ends: it is released where the gripper put it.
// Pushing: the objects in the gripper's box ahead of its motion move with
// it.
void WorldModel::FollowGripper(const GripperPose& gripper) {
  const P g{gripper.position.x(), gripper.position.y(), gripper.position.z()};
  const P before = has_gripper_ ? gripper_ : g;
  gripper_ = g;
  has_gripper_ = true;
  if (gripper.pushing) {
    const double dx = g.x - before.x;
    const double dy = g.y - before.y;
    for (size_t i = 0; i < objects_.size(); ++i) {
      Track& t = objects_[i];
      if (static_cast<int>(i) == held_ || !InOcclusionBox(t, before)) continue;
      if ((t.occlusion.x - before.x) * dx + (t.occlusion.y - before.y) * dy <=
          0.0) {
        continue;  // behind the fingers
      }
      t.occlusion.x += dx;
      t.occlusion.y += dy;
    }
  }
  if (!gripper.holding) {
    held_ = -1;
    return;
  }
  if (held_ >= 0) {
    Track& t = objects_[held_];
    t.occlusion = {g.x + grip_offset_.x, g.y + grip_offset_.y,
                   g.z + grip_offset_.z};
    return;
  }
  // Of the objects within hold_match_m horizontally, the one whose height
  // the fingers are at (the top of a stack, not the block under it): the
  // least vertical gap plus horizontal distance.
  double best = std::numeric_limits<double>::infinity();
  for (size_t i = 0; i < objects_.size(); ++i) {
    const Track& t = objects_[i];
    if (t.existence == v1::EXISTENCE_NO) continue;
    const double d = DistXy(g, t.occlusion);
    if (d >= options_.hold_match_m) continue;
    const double bottom = t.occlusion.z - t.size.z / 2.0;
    const double top = t.occlusion.z + t.size.z / 2.0;
    const double gap = std::abs(g.z - std::clamp(g.z, bottom, top));
    if (gap + d < best) {
      best = gap + d;
      held_ = static_cast<int>(i);
    }
  }
  if (held_ >= 0) {
    const Track& t = objects_[held_];
    grip_offset_ = {t.occlusion.x - g.x, t.occlusion.y - g.y,
                    t.occlusion.z - g.z};
  }
}

void WorldModel::Smooth(const v1::ObjectDetection& d, bool take,
                        Track* t) const {
  const P det{d.position().x(), d.position().y(), d.position().z()};
  t->size = {d.size().x(), d.size().y(), d.size().z()};
  if (take || Dist(det, t->pos) > options_.jump_m) {
    t->pos = det;
  } else {
    const double k = options_.smoothing_gain;
    t->pos = {t->pos.x + k * (det.x - t->pos.x),
              t->pos.y + k * (det.y - t->pos.y),
              t->pos.z + k * (det.z - t->pos.z)};
  }
  t->occlusion = t->pos;
}

// As the simulator: a seen object takes the support it rests on if that is
// believed present (here inferred from positions and sizes); unseen
// objects keep their last relation; objects believed gone have none.
void WorldModel::UpdateRelation(int i) {
  Track& a = objects_[i];
  if (a.existence == v1::EXISTENCE_NO) {
    a.on = -1;
    return;
  }
  if (!a.seen) return;
  const double bottom = a.pos.z - a.size.z / 2.0;
  double best = options_.on_tolerance_m;
  int on = -1;
  for (size_t j = 0; j < objects_.size(); ++j) {
    const Track& b = objects_[j];
    if (static_cast<int>(j) == i || b.existence == v1::EXISTENCE_NO ||
        static_cast<int>(j) == held_) {
      continue;
    }
    const double gap = std::abs(bottom - (b.pos.z + b.size.z / 2.0));
    const bool overlap =
        std::abs(a.pos.x - b.pos.x) < (a.size.x + b.size.x) / 2.0 &&
        std::abs(a.pos.y - b.pos.y) < (a.size.y + b.size.y) / 2.0;
    if (overlap && gap <= best) {
      best = gap;
      on = static_cast<int>(j);
    }
  }
  a.on = on;
}

void WorldModel::Update(const v1::ObjectDetections& frame,
                        const GripperPose& gripper) {
  camera_ = {frame.camera_position().x(), frame.camera_position().y(),
             frame.camera_position().z()};
  FollowGripper(gripper);
  const P g{gripper.position.x(), gripper.position.y(), gripper.position.z()};
  for (Track& t : objects_) t.seen = false;
  for (const v1::ObjectDetection& d : frame.detections()) {
    if (d.source() != v1::ObjectDetection::SOURCE_TEMPLATE ||
        d.confidence() < options_.min_confidence) {
      continue;
    }
    auto it = std::find_if(objects_.begin(), objects_.end(),
                           [&](const Track& t) { return t.id == d.id(); });
    if (it == objects_.end()) {
      if (static_cast<int>(objects_.size() + segments_.size()) >=
          options_.max_tracks) {
        ++dropped_;
        continue;
      }
      Track t;
      t.id = d.id();
      t.type = d.type();
      t.existence = v1::EXISTENCE_NO;  // becomes YES below
      objects_.push_back(t);
      it = objects_.end() - 1;
    }
    if (it - objects_.begin() == held_) continue;  // in the hand: no update
    Track& t = *it;
    if (!d.type().empty()) t.type = d.type();
    Smooth(d, t.existence != v1::EXISTENCE_YES || t.sightings == 0, &t);
    t.seen = true;
    t.misses = 0;
    ++t.sightings;
    if (t.sightings >= options_.sightings_to_yes) {
      t.existence = v1::EXISTENCE_YES;
    }
  }
  for (size_t i = 0; i < objects_.size(); ++i) {
    Track& t = objects_[i];
    if (t.seen) continue;
    if (static_cast<int>(i) == held_) {
      t.existence = v1::EXISTENCE_UNKNOWN;
      continue;
    }
    // As in the simulator, an object believed gone may be hidden too: it
    // may have been missed while still there.
    if (Occluded(t, g)) {
      t.existence = v1::EXISTENCE_UNKNOWN;  // updates suspended
      continue;
    }
    t.sightings = 0;
    ++t.misses;
    if (t.misses >= options_.misses_to_no) t.existence = v1::EXISTENCE_NO;
  }
  for (size_t i = 0; i < objects_.size(); ++i) {
    UpdateRelation(static_cast<int>(i));
  }
  UpdateSegments(frame, g);
}

void WorldModel::MoveGripper(const GripperPose& gripper) {
  FollowGripper(gripper);
  const P g{gripper.position.x(), gripper.position.y(), gripper.position.z()};
  for (size_t i = 0; i < objects_.size(); ++i) {
    Track& t = objects_[i];
    if (static_cast<int>(i) == held_ || Occluded(t, g)) {
      t.existence = v1::EXISTENCE_UNKNOWN;
    }
  }
}

// Segments near a believed object are taken as that object (they do not
// count as seeing it: a box carries no identity); the others are matched
// to the nearest segment tracked, or start a new one; a segment missed
// misses_to_no frames while not occluded is forgotten.
void WorldModel::UpdateSegments(const v1::ObjectDetections& frame, const P& g) {
  for (Track& s : segments_) s.seen = false;
  for (const v1::ObjectDetection& d : frame.detections()) {
    if (d.source() != v1::ObjectDetection::SOURCE_SEGMENT ||
        d.confidence() < options_.min_confidence) {
      continue;
    }
    const P p{d.position().x(), d.position().y(), d.position().z()};
    const bool object =
        std::any_of(objects_.begin(), objects_.end(), [&](const Track& t) {
          return t.existence != v1::EXISTENCE_NO &&
                 Dist(t.occlusion, p) < options_.segment_match_m;
        });
    if (object) continue;
    Track* match = nullptr;
    double best = options_.segment_match_m;
    for (Track& s : segments_) {
      const double dist = Dist(s.pos, p);
      if (!s.seen && dist < best) {
        best = dist;
        match = &s;
      }
    }
    if (match == nullptr) {
      if (static_cast<int>(objects_.size() + segments_.size()) >=
          options_.max_tracks) {
        ++dropped_;
        continue;
      }
      segments_.emplace_back();
      match = &segments_.back();
      Smooth(d, true, match);
    } else {
      Smooth(d, false, match);
    }
    match->seen = true;
    match->misses = 0;
  }
  for (Track& s : segments_) {
    if (!s.seen && !Occluded(s, g)) ++s.misses;
  }
  std::erase_if(segments_, [&](const Track& s) {
    return s.misses >= options_.misses_to_no;
  });
}

void WorldModel::Beliefs(v1::ManipulationObservation* out) const {
  const double q = options_.quantum_m;
  out->clear_objects();
  for (const Track& t : objects_) {
    v1::ObjectBelief* b = out->add_objects();
    b->set_id(t.id);
    b->set_type(t.type);
    b->set_existence(t.existence);
    b->mutable_position()->set_x(Round(t.pos.x, q));
    b->mutable_position()->set_y(Round(t.pos.y, q));
    b->mutable_position()->set_z(Round(t.pos.z, q));
    if (t.on >= 0) {
      const Track& s = objects_[t.on];
      b->set_on(s.id);
      b->mutable_offset()->set_x(Round(t.pos.x - s.pos.x, q));
      b->mutable_offset()->set_y(Round(t.pos.y - s.pos.y, q));
      b->mutable_offset()->set_z(Round(t.pos.z - s.pos.z, q));
    }
  }
}

std::vector<v1::Vec3> WorldModel::segments() const {
  std::vector<v1::Vec3> out;
  for (const Track& s : segments_) {
    v1::Vec3& v = out.emplace_back();
    v.set_x(Round(s.pos.x, options_.quantum_m));
    v.set_y(Round(s.pos.y, options_.quantum_m));
    v.set_z(Round(s.pos.z, options_.quantum_m));
  }
  return out;
}

std::string WorldModel::held() const {
  return held_ >= 0 ? objects_[held_].id : std::string();
}

}  // namespace wentwrong::fusion
