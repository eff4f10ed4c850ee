#include "sim/world.h"

#include <algorithm>
#include <cmath>

namespace wentwrong::sim {

double Norm(Vec3d a) { return std::sqrt(a.x * a.x + a.y * a.y + a.z * a.z); }
double NormXy(Vec3d a) { return std::sqrt(a.x * a.x + a.y * a.y); }

std::vector<ObjectSpec> Catalogue(const WorldOptions& options) {
  const double b = options.block_size_m;
  return {
      {"block_a", "block", {b, b, b}, 0.06},
      {"block_b", "block", {b, b, b}, 0.06},
      {"block_c", "block", {b, b, b}, 0.06},
      {"powder_box", "powder_box", {0.07, 0.05, 0.12}, 0.35},
      {"milk_bottle", "milk_bottle", {0.065, 0.065, 0.20}, 0.50},
      {"grape_toy", "grape_toy", {0.06, 0.05, 0.04}, 0.05},
      {"pasta_box", "pasta_box", {0.19, 0.06, 0.23}, 0.50},
  };
}

int World::Find(std::string_view id) const {
  for (size_t i = 0; i < objects.size(); ++i) {
    if (objects[i].spec.id == id) return static_cast<int>(i);
  }
  return -1;
}

int LowestFailingLevel(const std::vector<StackLevel>& bottom_up) {
  const int n = static_cast<int>(bottom_up.size());
  for (int k = 0; k + 1 < n; ++k) {
    double mass = 0.0;
    double mx = 0.0;
    double my = 0.0;
    for (int j = k + 1; j < n; ++j) {
      mass += bottom_up[j].mass;
      mx += bottom_up[j].mass * bottom_up[j].x;
      my += bottom_up[j].mass * bottom_up[j].y;
    }
    const StackLevel& s = bottom_up[k];
    if (std::abs(mx / mass - s.x) > s.half_x ||
        std::abs(my / mass - s.y) > s.half_y) {
      return k;
    }
  }
  return -1;
}

std::vector<int> StackBelow(const World& world, int top) {
  std::vector<int> down;
  int i = top;
  // A chain longer than the object count would be a cycle; stop there.
  while (i >= 0 && down.size() <= world.objects.size()) {
    down.push_back(i);
    i = world.objects[i].on.empty() ? -1 : world.Find(world.objects[i].on);
  }
  return {down.rbegin(), down.rend()};
}

std::vector<StackLevel> StackLevels(const World& world,
                                    const std::vector<int>& stack) {
  std::vector<StackLevel> levels;
  for (int i : stack) {
    const ObjectState& o = world.objects[i];
    levels.push_back({o.pos.x, o.pos.y, o.spec.size.x / 2.0,
                      o.spec.size.y / 2.0, o.spec.mass_kg});
  }
  return levels;
}

int SurfaceBelow(const World& world, double x, double y, double z, int skip,
                 double* surface_z, double margin_x, double margin_y) {
  int best = -1;
  double best_z = 0.0;
  for (size_t i = 0; i < world.objects.size(); ++i) {
    const ObjectState& o = world.objects[i];
    if (static_cast<int>(i) == skip || !o.present || o.held || o.handled) {
      continue;
    }
    if (std::abs(x - o.pos.x) >= o.spec.size.x / 2.0 + margin_x ||
        std::abs(y - o.pos.y) >= o.spec.size.y / 2.0 + margin_y) {
      continue;
    }
    const double top = o.TopZ();
    if (top <= z + 1e-9 && top > best_z) {
      best = static_cast<int>(i);
      best_z = top;
    }
  }
  *surface_z = best_z;
  return best;
}

double LaserDistance(const World& world) {
  const Vec3d g = world.gripper;
  if (world.held >= 0) {
    return std::max(0.0, g.z - world.objects[world.held].TopZ());
  }
  double surface = 0.0;
  SurfaceBelow(world, g.x, g.y, g.z, -1, &surface);
  return std::max(0.0, g.z - surface);
}

namespace {

// Whether the segment a-b meets the axis-aligned box [lo, hi] (slabs).
bool SegmentHitsBox(Vec3d a, Vec3d b, Vec3d lo, Vec3d hi) {
  const double from[3] = {a.x, a.y, a.z};
  const double to[3] = {b.x, b.y, b.z};
  const double low[3] = {lo.x, lo.y, lo.z};
  const double high[3] = {hi.x, hi.y, hi.z};
  double t0 = 0.0;
  double t1 = 1.0;
  for (int k = 0; k < 3; ++k) {
    const double d = to[k] - from[k];
    if (std::abs(d) < 1e-12) {
      if (from[k] < low[k] || from[k] > high[k]) return false;
      continue;
    }
    double ta = (low[k] - from[k]) / d;
    double tb = (high[k] - from[k]) / d;
    if (ta > tb) std::swap(ta, tb);
    t0 = std::max(t0, ta);
    t1 = std::min(t1, tb);
    if (t0 > t1) return false;
  }
  return true;
}

}  // namespace

bool HiddenBehind(const World& world, const WorldOptions& options, int i) {
  const ObjectState& o = world.objects[i];
  const Vec3d camera{options.camera_x, options.camera_y, options.camera_z};
  // The camera sees an object by its top or by the face towards it (a
  // block under another still shows its front).
  const Vec3d points[2] = {
      {o.pos.x, o.pos.y, o.TopZ() + 0.001},
      {o.pos.x - o.spec.size.x / 2.0 - 0.001, o.pos.y, o.pos.z}};
  for (const Vec3d& p : points) {
    bool blocked = false;
    for (size_t j = 0; j < world.objects.size() && !blocked; ++j) {
      const ObjectState& other = world.objects[j];
      if (static_cast<int>(j) == i || !other.present || other.held ||
          other.handled) {
        continue;
      }
      const Vec3d half = 0.5 * other.spec.size;
      blocked = SegmentHitsBox(camera, p, other.pos - half, other.pos + half);
    }
    if (!blocked) return false;
  }
  return true;
}

bool InView(const WorldOptions& o, Vec3d p) {
  return p.x >= o.view_x_min && p.x <= o.view_x_max && p.y >= o.view_y_min &&
         p.y <= o.view_y_max && p.z <= o.view_z_max;
}

bool OnTable(const WorldOptions& o, Vec3d p) {
  return p.x >= o.table_x_min && p.x <= o.table_x_max && p.y >= o.table_y_min &&
         p.y <= o.table_y_max;
}

}  // namespace wentwrong::sim
