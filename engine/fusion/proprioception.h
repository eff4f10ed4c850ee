// The gripper's own sensors as the paper's fused modalities: the gripper
// state from the finger position, the force normalised to 0..100, and the
// laser distance clipped to the sensor's range. docs/fusion.md gives the
// rules. Pure functions: thread-safe.
#pragma once

#include <cmath>

#include "wentwrong/v1/observation.pb.h"
#include "wentwrong/v1/raw.pb.h"

namespace wentwrong::fusion {

// Every field has the documented default.
struct ProprioceptionOptions {
  // The force sensor's range, N: force_n / range * 100 is the paper's
  // normalised force, clipped to 0..100.
  double force_range_n = 35.0;
  // Gripper state with hysteresis: open above open_above, closed below
  // closed_below, unchanged between (finger position 0..100).
  double open_above = 60.0;
  double closed_below = 40.0;
  // The fingers hold something when they press with at least hold_force_n
  // while open at least hold_min_finger (not shut on nothing, as in a
  // push): the gripper is then closed whatever the finger position (an
  // object keeps the fingers apart), and the world model takes the object
  // between them as held.
  double hold_force_n = 3.0;
  double hold_min_finger = 5.0;
  // Fingers that moved more than this since the previous tick's reading
  // are closing (CLOSED) or opening (OPEN) whatever their position: the
  // state follows the command at once rather than when the fingers cross
  // a threshold (0..100 units; the fingers travel about 30 a tick, the
  // sensor's noise is under 1).
  double moving_units = 5.0;
  // The laser's maximum range, m (no return).
  double laser_max_m = 0.80;
};

// Whether `reading` shows the fingers holding an object (see
// ProprioceptionOptions::hold_force_n).
bool Holding(const ProprioceptionOptions& options,
             const v1::GripperReading& reading);

// Whether `reading` shows shut fingers pressing on something with at least
// hold_force_n (a push).
bool Pushing(const ProprioceptionOptions& options,
             const v1::GripperReading& reading);

// Writes the gripper state, finger position (0..100, 0.1 units) and
// normalised force (0..100, 0.1 units) of `reading` into `out`; `previous`
// is the state the tick before (UNSPECIFIED at first) for the hysteresis,
// and `previous_finger` the finger position then (NaN when unknown). The
// state is CLOSED when holding, when the fingers closed by more than
// moving_units since, or below closed_below; else OPEN when they opened by
// more than moving_units or are above open_above; else `previous` (CLOSED
// when that is UNSPECIFIED, as a gripper at rest is).
void FuseGripper(const ProprioceptionOptions& options,
                 const v1::GripperReading& reading, v1::GripperState previous,
                 v1::ManipulationObservation* out,
                 double previous_finger = std::nan(""));

// The laser distance clipped to [0, laser_max_m] and rounded to 1 mm.
double FuseLaser(const ProprioceptionOptions& options,
                 const v1::LaserReading& reading);

}  // namespace wentwrong::fusion
