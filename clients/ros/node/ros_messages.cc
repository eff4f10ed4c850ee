#include "clients/ros/node/ros_messages.h"

#include <exception>

#include "absl/strings/str_cat.h"
#include "clients/ros/core/mapping.h"

namespace wentwrong::ros_bridge {
namespace {

RobotMessage Base(const std::string& topic, const char* type,
                  const ros::Time& stamp, const ros::Time& receipt) {
  RobotMessage out;
  out.topic = topic;
  out.type = type;
  out.stamp_ns = Nanos(stamp);
  out.receipt_ns = Nanos(receipt);
  return out;
}

template <typename T>
absl::StatusOr<RobotMessage> Instantiate(const rosbag::MessageInstance& m) {
  boost::shared_ptr<T> message = m.instantiate<T>();
  if (message == nullptr) {
    return absl::InvalidArgumentError("the message does not deserialise");
  }
  if constexpr (std::is_same_v<T, std_msgs::String>) {
    return FromRos(message->data, m.getTopic(), m.getTime());
  } else if constexpr (std::is_same_v<T, std_msgs::Float64MultiArray>) {
    return FromRos(message->data, m.getTopic(), m.getTime());
  } else {
    return FromRos(*message, m.getTopic(), m.getTime());
  }
}

}  // namespace

RobotMessage FromRos(const sensor_msgs::JointState& m, const std::string& topic,
                     const ros::Time& receipt) {
  RobotMessage out = Base(topic, kJointStateType, m.header.stamp, receipt);
  out.names = m.name;
  out.position = m.position;
  out.effort = m.effort;
  return out;
}

RobotMessage FromRos(const geometry_msgs::WrenchStamped& m,
                     const std::string& topic, const ros::Time& receipt) {
  RobotMessage out = Base(topic, kWrenchStampedType, m.header.stamp, receipt);
  out.vec = {m.wrench.force.x, m.wrench.force.y, m.wrench.force.z};
  return out;
}

RobotMessage FromRos(const geometry_msgs::PointStamped& m,
                     const std::string& topic, const ros::Time& receipt) {
  RobotMessage out = Base(topic, kPointStampedType, m.header.stamp, receipt);
  out.vec = {m.point.x, m.point.y, m.point.z};
  return out;
}

RobotMessage FromRos(const geometry_msgs::PoseStamped& m,
                     const std::string& topic, const ros::Time& receipt) {
  RobotMessage out = Base(topic, kPoseStampedType, m.header.stamp, receipt);
  out.vec = {m.pose.position.x, m.pose.position.y, m.pose.position.z};
  return out;
}

RobotMessage FromRos(const sensor_msgs::Range& m, const std::string& topic,
                     const ros::Time& receipt) {
  RobotMessage out = Base(topic, kRangeType, m.header.stamp, receipt);
  out.range = m.range;
  out.min_range = m.min_range;
  out.max_range = m.max_range;
  return out;
}

RobotMessage FromRos(const sensor_msgs::LaserScan& m, const std::string& topic,
                     const ros::Time& receipt) {
  RobotMessage out = Base(topic, kLaserScanType, m.header.stamp, receipt);
  out.ranges.assign(m.ranges.begin(), m.ranges.end());
  out.min_range = m.range_min;
  out.max_range = m.range_max;
  return out;
}

RobotMessage FromRos(const std::string& data, const std::string& topic,
                     const ros::Time& receipt) {
  RobotMessage out = Base(topic, kStringType, ros::Time(), receipt);
  out.text = data;
  return out;
}

RobotMessage FromRos(const std::vector<double>& data, const std::string& topic,
                     const ros::Time& receipt) {
  RobotMessage out = Base(topic, kFloat64ArrayType, ros::Time(), receipt);
  out.values = data;
  return out;
}

absl::StatusOr<RobotMessage> FromBag(const rosbag::MessageInstance& m,
                                     const std::string& expected_type) {
  const std::string& type = m.getDataType();
  auto bad = [&](const std::string& what) {
    return absl::InvalidArgumentError(absl::StrCat(
        m.getTopic(), " (", type, ") at ", m.getTime().toSec(), ": ", what));
  };
  if (type != expected_type) {
    return bad(
        absl::StrCat("the mapping reads ", expected_type, " on this topic"));
  }
  try {
    absl::StatusOr<RobotMessage> out;
    if (type == kJointStateType) {
      out = Instantiate<sensor_msgs::JointState>(m);
    } else if (type == kWrenchStampedType) {
      out = Instantiate<geometry_msgs::WrenchStamped>(m);
    } else if (type == kPointStampedType) {
      out = Instantiate<geometry_msgs::PointStamped>(m);
    } else if (type == kPoseStampedType) {
      out = Instantiate<geometry_msgs::PoseStamped>(m);
    } else if (type == kRangeType) {
      out = Instantiate<sensor_msgs::Range>(m);
    } else if (type == kLaserScanType) {
      out = Instantiate<sensor_msgs::LaserScan>(m);
    } else if (type == kStringType) {
      out = Instantiate<std_msgs::String>(m);
    } else if (type == kFloat64ArrayType) {
      out = Instantiate<std_msgs::Float64MultiArray>(m);
    } else {
      return bad("not a message type the bridge reads");
    }
    if (!out.ok()) return bad(std::string(out.status().message()));
    return out;
  } catch (const std::exception& e) {
    return bad(absl::StrCat("does not deserialise: ", e.what()));
  }
}

}  // namespace wentwrong::ros_bridge
