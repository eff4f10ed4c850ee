// The gripper's own sensors as the paper's fused modalities: the gripper
// state from the finger position, the force normalised to 0..100, and the
// laser distance clipped to the sensor's range.
#pragma once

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
  // The laser's maximum range, m (no return).
  double laser_max_m = 0.80;
};

// Writes the gripper state, finger position and normalised force of
// `reading` into `out`; `previous` is the state the tick before
// (UNSPECIFIED at first) for the hysteresis.
void FuseGripper(const ProprioceptionOptions& options,
                 const v1::GripperReading& reading, v1::GripperState previous,
                 v1::ManipulationObservation* out);

// The laser distance clipped to [0, laser_max_m].
double FuseLaser(const ProprioceptionOptions& options,
                 const v1::LaserReading& reading);

}  // namespace wentwrong::fusion
