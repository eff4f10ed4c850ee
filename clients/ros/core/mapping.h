// The bridge's mapping file (docs/ros.md, "The mapping file"): which robot
// topic feeds which field of the raw samples (raw.proto) or the fused
// observation (observation.proto), and which topics start and end episodes
// and carry the plan's events. JSON, read with nlohmann_json. No ROS types:
// the ROS 1 node, the bag commands and a later ROS 2 adapter share it.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/statusor.h"

namespace wentwrong::ros_bridge {

// The message types an input may have (their ROS names).
inline constexpr char kJointStateType[] = "sensor_msgs/JointState";
inline constexpr char kWrenchStampedType[] = "geometry_msgs/WrenchStamped";
inline constexpr char kPointStampedType[] = "geometry_msgs/PointStamped";
inline constexpr char kPoseStampedType[] = "geometry_msgs/PoseStamped";
inline constexpr char kRangeType[] = "sensor_msgs/Range";
inline constexpr char kLaserScanType[] = "sensor_msgs/LaserScan";
inline constexpr char kStringType[] = "std_msgs/String";
inline constexpr char kFloat64ArrayType[] = "std_msgs/Float64MultiArray";

// What an input feeds.
enum class Feed {
  kFingerPosition,   // "gripper.finger_position": JointState
  kGripperForce,     // "gripper.force_n": JointState or WrenchStamped
  kGripperPosition,  // "gripper.position": PointStamped or PoseStamped
  kLaser,            // "laser.distance_m": Range or LaserScan
  kAudio,            // "audio": String, envelope "audio"
  kObjects,          // "objects": String, envelope "objects"
  kObservation,      // "observation": String, envelope "observation" (fused)
  kGeneric,          // "generic": Float64MultiArray, named columns
};

// The name of `feed` as the mapping file spells it.
const char* FeedName(Feed feed);

struct InputMapping {
  std::string topic;  // required, starts with '/'
  std::string type;   // one of the types above, required
  Feed feed = Feed::kFingerPosition;
  // JointState: the joint whose position (kFingerPosition) or effort
  // (kGripperForce) is read. Default empty: the first joint.
  std::string joint;
  // WrenchStamped: the force component read, "x", "y", "z" or "norm"
  // (default "norm": the magnitude).
  std::string component = "norm";
  // LaserScan: the index of the beam read; -1 (default): the middle one.
  int64_t beam = -1;
  // The value sent is scale * reading + offset (defaults 1 and 0), e.g.
  // a finger opening in metres (0..0.08) to 0..100 with scale 1250.
  double scale = 1.0;
  double offset = 0.0;
  // Float64MultiArray (kGeneric): the column name of each element, in
  // order; the array must have exactly this many.
  std::vector<std::string> columns;
};

struct BridgeMapping {
  // std_msgs/String envelopes "start" and "end" (docs/ros.md). Default
  // "/wentwrong/episode".
  std::string episode_topic = "/wentwrong/episode";
  // std_msgs/String envelopes "plan". Empty: no plan events.
  std::string plan_topic;
  // std_msgs/String envelopes "label" (import-rosbag only). Empty: none.
  std::string label_topic;
  std::vector<InputMapping> inputs;
  // A gripper reading (one per finger-position message) waits for the
  // other gripper inputs' messages of its time, at most this long in robot
  // time (the finger topic's newer stamps), s. Default 0.1.
  double gripper_wait_s = 0.1;
  // Requests are held this long in robot time (the newest message's) and
  // sent in time order, so that topics delivered out of step with each
  // other reach wentwrongd as the robot stamped them, s. Default 0.25
  // (wentwrongd waits --raw-max-wait, 0.3 s, more for late samples).
  double reorder_s = 0.25;
  // Bounds on what is held, whatever the stamps say (each 1 or more):
  // requests held for reordering (default 65536; past it the oldest go),
  // gripper readings waiting for their parts (4096; past it all go),
  // messages kept per gripper part topic (256), bytes of messages kept
  // while no episode runs (16 MiB; past it the oldest are dropped).
  uint64_t max_held_requests = 65536;
  uint64_t max_pending_readings = 4096;
  uint64_t max_part_history = 256;
  uint64_t max_kept_bytes = 16 << 20;

  // The input that reads `feed`, or null.
  const InputMapping* Find(Feed feed) const;
  // Whether any input feeds raw samples (the others feed observations).
  bool raw() const;
};

// Parses a mapping file's text; `source` (e.g. the file name) prefixes
// every error. InvalidArgument naming the key, e.g.
// "robot.json: inputs[2].type: \"sensor_msgs/Imu\" cannot feed laser.distance_m
// (want sensor_msgs/Range or sensor_msgs/LaserScan)", for: text that is not
// a JSON object, an unknown key, a missing or empty topic, an unknown feed
// or type, a type that cannot feed its field, a feed given twice, a topic
// given twice (but a JointState feeding both finger position and force),
// raw and fused (or generic) inputs mixed, no input at all, no finger
// position input when other gripper inputs are given, a component other
// than x, y, z or norm, a scale or offset that is not finite,
// gripper_wait_s or reorder_s outside 0..10, generic inputs without columns or
// with a column twice.
[[nodiscard]] absl::StatusOr<BridgeMapping> ParseMapping(
    const std::string& text, const std::string& source);

// Reads and parses a mapping file; NotFound or InvalidArgument naming it.
[[nodiscard]] absl::StatusOr<BridgeMapping> ReadMappingFile(
    const std::string& path);

}  // namespace wentwrong::ros_bridge
