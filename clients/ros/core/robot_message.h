// One message of a robot topic, as the bridge's core sees it: the fields of
// the ROS message types the mapping knows (mapping.h), copied out of ROS's
// own types by the adapter (clients/ros/node/ros_messages.h for ROS 1), so
// that the core never sees a ROS type. And the JSON envelope that
// std_msgs/String topics carry (docs/ros.md, "JSON messages").
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"

namespace wentwrong::ros_bridge {

struct RobotMessage {
  std::string topic;
  std::string type;  // its ROS type, e.g. "sensor_msgs/JointState"
  // header.stamp in nanoseconds of ROS time; 0 when the type has no header
  // or the stamp was left 0 (then receipt_ns is used).
  int64_t stamp_ns = 0;
  // ROS time when the message came (ros::Time::now(): the bag's clock
  // under use_sim_time), nanoseconds.
  int64_t receipt_ns = 0;
  // sensor_msgs/JointState.
  std::vector<std::string> names;
  std::vector<double> position;
  std::vector<double> effort;
  // WrenchStamped: wrench.force; PointStamped: point; PoseStamped:
  // pose.position.
  std::array<double, 3> vec = {0, 0, 0};
  // sensor_msgs/Range (range, min_range, max_range) and LaserScan
  // (ranges, range_min, range_max).
  double range = 0;
  double min_range = 0;
  double max_range = 0;
  std::vector<double> ranges;
  // std_msgs/Float64MultiArray.data.
  std::vector<double> values;
  // std_msgs/String.data.
  std::string text;

  // stamp_ns, or receipt_ns when there is no stamp.
  int64_t time_ns() const { return stamp_ns != 0 ? stamp_ns : receipt_ns; }
};

// A std_msgs/String message of the bridge's JSON form:
//   {"stamp": {"sec": S, "nsec": N}, "<kind>": <body>}
// with exactly one kind: "start" (a Start in protobuf's JSON mapping),
// "end" ({}), "plan" (a PlanEvent; its t is set from the stamp), "audio"
// (an AudioChunk), "objects" (ObjectDetections), "observation" (an
// Observation; t from the stamp) or "label" ({"episode_id", "cause",
// "onset_t"}: import-rosbag only). The stamp may be left out (receipt
// time is used).
struct Envelope {
  std::string kind;
  std::optional<int64_t> stamp_ns;
  std::string body;  // the body as JSON text
};

// Parses an envelope. InvalidArgument saying what is wrong: not JSON, not
// an object, no kind or two, an unknown kind, a stamp that is not
// {"sec": >= 0, "nsec": 0 .. 999999999}.
[[nodiscard]] absl::StatusOr<Envelope> ParseEnvelope(const std::string& text);

// The JSON text of an envelope (the inverse of ParseEnvelope); `body` is
// JSON text.
std::string EnvelopeJson(const std::string& kind, int64_t stamp_ns,
                         const std::string& body);

// Seconds from `from_ns` to `to_ns`, exact to the nanosecond: the integer
// difference divided by 1e9 (so 300000000 ns is the double nearest 0.3).
double SecondsBetween(int64_t from_ns, int64_t to_ns);

// The nanoseconds of `seconds` (rounded to the nearest).
int64_t ToNanos(double seconds);

}  // namespace wentwrong::ros_bridge
