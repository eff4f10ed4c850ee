#include "engine/fusion/proprioception.h"

#include <algorithm>
#include <cmath>

namespace wentwrong::fusion {
namespace {

// Rounds to a multiple of `quantum` (a power of ten) as the simulator does,
// never giving -0.
double Round(double v, double quantum) {
  const double inverse = std::round(1.0 / quantum);
  const double r = std::round(v * inverse) / inverse;
  return r == 0.0 ? 0.0 : r;
}

}  // namespace

bool Holding(const ProprioceptionOptions& options,
             const v1::GripperReading& reading) {
  return reading.force_n() >= options.hold_force_n &&
         reading.finger_position() >= options.hold_min_finger;
}

bool Pushing(const ProprioceptionOptions& options,
             const v1::GripperReading& reading) {
  return reading.force_n() >= options.hold_force_n &&
         reading.finger_position() < options.hold_min_finger;
}

void FuseGripper(const ProprioceptionOptions& options,
                 const v1::GripperReading& reading, v1::GripperState previous,
                 v1::ManipulationObservation* out, double previous_finger) {
  const double finger = std::clamp(reading.finger_position(), 0.0, 100.0);
  // NaN when the previous position is unknown: neither test passes.
  const double moved = finger - previous_finger;
  v1::GripperState state = previous;
  if (Holding(options, reading) || moved < -options.moving_units ||
      finger < options.closed_below) {
    state = v1::GRIPPER_STATE_CLOSED;
  } else if (moved > options.moving_units || finger > options.open_above) {
    state = v1::GRIPPER_STATE_OPEN;
  } else if (state == v1::GRIPPER_STATE_UNSPECIFIED) {
    state = v1::GRIPPER_STATE_CLOSED;
  }
  out->set_gripper(state);
  out->set_finger_position(Round(finger, 0.1));
  const double force = 100.0 * reading.force_n() / options.force_range_n;
  out->set_gripper_force(Round(std::clamp(force, 0.0, 100.0), 0.1));
}

double FuseLaser(const ProprioceptionOptions& options,
                 const v1::LaserReading& reading) {
  return Round(std::clamp(reading.distance_m(), 0.0, options.laser_max_m),
               0.001);
}

}  // namespace wentwrong::fusion
