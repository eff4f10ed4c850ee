// The simulated table top: objects, the arm's gripper and the physics the
// simulator needs (resting, stacking, the tower stability rule, the laser's
// ray). Coordinates are metres in the table frame: x away from the robot,
// y to its left, z up from the table surface.
#pragma once

#include <string>
#include <string_view>
#include <vector>

namespace wentwrong::sim {

struct Vec3d {
  double x = 0.0;
  double y = 0.0;
  double z = 0.0;
};
inline Vec3d operator+(Vec3d a, Vec3d b) {
  return {a.x + b.x, a.y + b.y, a.z + b.z};
}
inline Vec3d operator-(Vec3d a, Vec3d b) {
  return {a.x - b.x, a.y - b.y, a.z - b.z};
}
inline Vec3d operator*(double s, Vec3d a) {
  return {s * a.x, s * a.y, s * a.z};
}
double Norm(Vec3d a);
double NormXy(Vec3d a);

// What the world is made of; every field has the documented default.
struct WorldOptions {
  // Edge of the cubic blocks, m (the paper's "three cubic blocks").
  double block_size_m = 0.05;
  // Where objects are laid out at the start, table frame, m.
  double layout_x_min = 0.45;
  double layout_x_max = 0.80;
  double layout_y_min = -0.30;
  double layout_y_max = 0.30;
  // Free space kept between the footprints of objects laid out, m.
  double layout_clearance_m = 0.04;
  // The table top; an object coming to rest beyond it falls off, m.
  double table_x_min = 0.25;
  double table_x_max = 1.00;
  double table_y_min = -0.55;
  double table_y_max = 0.55;
  // The head camera's view of the table: objects outside it are not seen.
  double view_x_min = 0.25;
  double view_x_max = 1.00;
  double view_y_min = -0.50;
  double view_y_max = 0.50;
  double view_z_max = 0.60;
  // Head camera position (line-of-sight occlusion by the arm), m.
  double camera_x = 0.05;
  double camera_y = 0.0;
  double camera_z = 0.75;
  // The arm's home pose beside the table (start and end of every plan), m.
  double home_x = 0.30;
  double home_y = -0.42;
  double home_z = 0.30;
  // How many of the four household objects (powder box, milk bottle, grape
  // toy, pasta box) share the table with the three blocks.
  int min_household = 2;
  int max_household = 4;
};

struct ObjectSpec {
  std::string id;    // "block_a", "milk_bottle", ...
  std::string type;  // "block", "milk_bottle", ...
  Vec3d size;        // extent along x, y, z, m
  double mass_kg = 0.1;
};

// The three blocks then the four household objects of the paper's world.
std::vector<ObjectSpec> Catalogue(const WorldOptions& options);

struct ObjectState {
  ObjectSpec spec;
  Vec3d pos;             // centre
  bool present = true;   // in the scene: false once out of view or fallen off
  std::string on;        // id of the object it rests on; empty: table/hand
  bool held = false;     // in the robot's gripper
  bool handled = false;  // in a person's hand
  bool falling = false;  // toppling off a tower
  int hidden_steps = 0;  // > 0: lies hidden behind clutter this many steps
  double TopZ() const { return pos.z + spec.size.z / 2.0; }
  double BottomZ() const { return pos.z - spec.size.z / 2.0; }
};

struct World {
  std::vector<ObjectState> objects;
  Vec3d gripper;              // fingertip centre
  double finger = 0.0;        // true finger opening, 0 (closed) .. 100 (8 cm)
  bool gripper_open = false;  // the commanded state
  int held = -1;              // index of the object in the gripper, or -1
  double grip_force_n = 0.0;  // true force at the fingers, N
  bool clutter = false;       // a collapse has scattered objects ...
  Vec3d clutter_center;       // ... around this point
  // Index of the object `id`, or -1.
  int Find(std::string_view id) const;
};

// One level of a stack, bottom first: a footprint centre, half extents and
// a mass.
struct StackLevel {
  double x = 0.0;
  double y = 0.0;
  double half_x = 0.0;
  double half_y = 0.0;
  double mass = 1.0;
};

// The tower stability rule: level k supports everything above it, which
// stays up only while the centre of mass of levels k+1.. lies over level
// k's footprint (|com - centre| <= half extent on both axes). Returns the
// lowest level whose load falls off it, or -1 if the stack holds. Stacks of
// fewer than two levels hold.
int LowestFailingLevel(const std::vector<StackLevel>& bottom_up);

// The objects of the stack that `top` stands on, bottom first, following
// `on` down to the table (ends with `top`).
std::vector<int> StackBelow(const World& world, int top);

// The stack under `top` as levels for LowestFailingLevel.
std::vector<StackLevel> StackLevels(const World& world,
                                    const std::vector<int>& stack);

// The object whose top is the highest surface under the point (x, y) below
// height z, skipping `skip` and objects not present, held or handled; -1 for
// the table. `surface_z` receives the height of that surface. With margins,
// the point becomes a footprint of those half extents: any overlap counts
// (an object set down half over an edge rests on it, then the stability
// rule decides whether it stays).
int SurfaceBelow(const World& world, double x, double y, double z, int skip,
                 double* surface_z, double margin_x = 0.0,
                 double margin_y = 0.0);

// True distance from the gripper's laser straight down to the nearest
// surface (the held object's top when the gripper holds one), m.
double LaserDistance(const World& world);

// Whether a point lies inside the camera's view volume.
bool InView(const WorldOptions& options, Vec3d p);

// Whether the camera's lines of sight to the top of object `i` and to the
// centre of its face towards the camera both pass through other objects
// present on the table (not held, not in a hand): objects behind tall ones
// are hidden.
bool HiddenBehind(const World& world, const WorldOptions& options, int i);

// Whether a point lies over the table top.
bool OnTable(const WorldOptions& options, Vec3d p);

}  // namespace wentwrong::sim
