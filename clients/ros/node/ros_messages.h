// ROS 1 messages as the bridge's core reads them (core/robot_message.h):
// the only place that copies fields out of ROS's types, shared by the node
// (live topics) and the bag commands (bag messages).
#pragma once

#include <cstdint>
#include <string>

#include "absl/status/statusor.h"
#include "clients/ros/core/robot_message.h"
#include "geometry_msgs/PointStamped.h"
#include "geometry_msgs/PoseStamped.h"
#include "geometry_msgs/WrenchStamped.h"
#include "ros/time.h"
#include "rosbag/message_instance.h"
#include "sensor_msgs/JointState.h"
#include "sensor_msgs/LaserScan.h"
#include "sensor_msgs/Range.h"
#include "std_msgs/Float64MultiArray.h"
#include "std_msgs/String.h"

namespace wentwrong::ros_bridge {

inline int64_t Nanos(const ros::Time& t) {
  return static_cast<int64_t>(t.toNSec());
}
inline ros::Time RosTime(int64_t ns) {
  ros::Time t;
  t.fromNSec(static_cast<uint64_t>(ns));
  return t;
}

// Each fills a RobotMessage of `topic` received at `receipt` (ROS time).
RobotMessage FromRos(const sensor_msgs::JointState& m, const std::string& topic,
                     const ros::Time& receipt);
RobotMessage FromRos(const geometry_msgs::WrenchStamped& m,
                     const std::string& topic, const ros::Time& receipt);
RobotMessage FromRos(const geometry_msgs::PointStamped& m,
                     const std::string& topic, const ros::Time& receipt);
RobotMessage FromRos(const geometry_msgs::PoseStamped& m,
                     const std::string& topic, const ros::Time& receipt);
RobotMessage FromRos(const sensor_msgs::Range& m, const std::string& topic,
                     const ros::Time& receipt);
RobotMessage FromRos(const sensor_msgs::LaserScan& m, const std::string& topic,
                     const ros::Time& receipt);
RobotMessage FromRos(const std::string& data, const std::string& topic,
                     const ros::Time& receipt);  // std_msgs/String
RobotMessage FromRos(const std::vector<double>& data, const std::string& topic,
                     const ros::Time& receipt);  // std_msgs/Float64MultiArray

// A bag's message (its record time as the receipt). InvalidArgument naming
// the topic and the message type when the type is not one the mapping can
// read (`expected_type`, its ROS name, differs from the bag's) or the
// message does not deserialise.
[[nodiscard]] absl::StatusOr<RobotMessage> FromBag(
    const rosbag::MessageInstance& m, const std::string& expected_type);

}  // namespace wentwrong::ros_bridge
