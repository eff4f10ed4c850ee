// wentwrong-ros-bridge: a ROS 1 node that streams a robot's topics to
// wentwrongd and publishes its verdicts (docs/ros.md). It subscribes to the
// topics of its mapping file, hands each message to the ROS-free
// BridgeStreamer (clients/ros/core/) and publishes what it answers on
// /wentwrong/step, /wentwrong/identification and /wentwrong/status
// (std_msgs/String, JSON). Private parameters:
//   ~mapping        the mapping file (required)
//   ~servers        HOST:PORT[,HOST:PORT...] of wentwrongd (required)
//   ~tls_ca ~tls_cert ~tls_key ~tls_server_name ~token_file   as wentwrong
//                   replay's flags (docs/security.md); default none
//   ~stale_after    s a mapped topic may be silent in an episode before it
//                   is reported (default 2)
//   ~idle_end       s every mapped topic may be silent before the episode
//                   is ended (default 10)
//   ~publish_steps  publish every step (default true)
//   ~max_attempts   streams tried per episode (default 5)
//   ~connect_timeout  s per attempt (default 5)
//   ~queue_size     subscriber queue per topic (default 1000)
//   ~requests_log   a file that gets every request sent, as JSON lines
//                   (default none)
#include <cstdio>
#include <memory>
#include <set>
#include <string>
#include <type_traits>
#include <vector>

#include "absl/strings/str_split.h"
#include "clients/ros/core/bridge_streamer.h"
#include "clients/ros/node/ros_messages.h"
#include "ros/ros.h"

namespace wentwrong::ros_bridge {
namespace {

std::string Param(ros::NodeHandle& nh, const std::string& name,
                  const std::string& fallback) {
  std::string value;
  return nh.getParam(name, value) ? value : fallback;
}

double Param(ros::NodeHandle& nh, const std::string& name, double fallback) {
  double value;
  return nh.getParam(name, value) ? value : fallback;
}

int Param(ros::NodeHandle& nh, const std::string& name, int fallback) {
  int value;
  return nh.getParam(name, value) ? value : fallback;
}

class Node {
 public:
  explicit Node(ros::NodeHandle& nh) : nh_(nh) {}

  // Reads the parameters and subscribes; false (after logging why) when a
  // parameter is missing or wrong.
  bool Init(ros::NodeHandle& private_nh) {
    const std::string mapping_path = Param(private_nh, "mapping", "");
    const std::string servers = Param(private_nh, "servers", "");
    if (mapping_path.empty() || servers.empty()) {
      ROS_FATAL("wentwrong-ros-bridge: ~mapping and ~servers are required");
      return false;
    }
    absl::StatusOr<BridgeMapping> mapping = ReadMappingFile(mapping_path);
    if (!mapping.ok()) {
      ROS_FATAL("wentwrong-ros-bridge: %s",
                mapping.status().ToString().c_str());
      return false;
    }
    StreamerOptions options;
    options.retry.targets = absl::StrSplit(servers, ',', absl::SkipEmpty());
    options.retry.max_attempts = Param(private_nh, "max_attempts", 5);
    options.retry.connect_timeout_s = Param(private_nh, "connect_timeout", 5.0);
    options.stale_after_s = Param(private_nh, "stale_after", 2.0);
    options.requests_log = Param(private_nh, "requests_log", "");
    options.idle_end_s = Param(private_nh, "idle_end", 10.0);
    bool publish_steps = true;
    private_nh.param("publish_steps", publish_steps, true);
    options.publish_steps = publish_steps;
    client::ChannelSecurity security;
    security.tls_ca = Param(private_nh, "tls_ca", "");
    security.tls_cert = Param(private_nh, "tls_cert", "");
    security.tls_key = Param(private_nh, "tls_key", "");
    security.tls_server_name = Param(private_nh, "tls_server_name", "");
    const std::string token_file = Param(private_nh, "token_file", "");
    if (!token_file.empty()) {
      absl::StatusOr<std::string> token = client::ReadTokenFile(token_file);
      if (!token.ok()) {
        ROS_FATAL("wentwrong-ros-bridge: ~token_file: %s",
                  token.status().ToString().c_str());
        return false;
      }
      security.token = *token;
    }
    if (security.tls() || !security.token.empty()) {
      const int max_bytes = options.retry.max_message_bytes;
      options.retry.make_channel = [security, max_bytes](const std::string& t) {
        return client::MakeChannel(t, security, max_bytes);
      };
    }
    absl::Status valid = ValidateStreamerOptions(options);
    if (!valid.ok()) {
      ROS_FATAL("wentwrong-ros-bridge: ~%s", valid.ToString().c_str());
      return false;
    }
    step_ = nh_.advertise<std_msgs::String>("/wentwrong/step", 1000);
    identification_ =
        nh_.advertise<std_msgs::String>("/wentwrong/identification", 100);
    status_ = nh_.advertise<std_msgs::String>("/wentwrong/status", 100);
    streamer_ = std::make_unique<BridgeStreamer>(
        *mapping, options,
        [this](const std::string& channel, const std::string& json) {
          std_msgs::String m;
          m.data = json;
          if (channel == kStepChannel) step_.publish(m);
          if (channel == kIdentificationChannel) identification_.publish(m);
          if (channel == kStatusChannel) status_.publish(m);
        },
        [](bool warning, const std::string& line) {
          if (warning) {
            ROS_WARN("%s", line.c_str());
          } else {
            ROS_INFO("%s", line.c_str());
          }
        });
    const int queue = Param(private_nh, "queue_size", 1000);
    Subscribe<std_msgs::String>(mapping->episode_topic, queue);
    if (!mapping->plan_topic.empty()) {
      Subscribe<std_msgs::String>(mapping->plan_topic, queue);
    }
    for (const InputMapping& input : mapping->inputs) {
      if (subscribed_.count(input.topic)) continue;
      if (input.type == kJointStateType) {
        Subscribe<sensor_msgs::JointState>(input.topic, queue);
      } else if (input.type == kWrenchStampedType) {
        Subscribe<geometry_msgs::WrenchStamped>(input.topic, queue);
      } else if (input.type == kPointStampedType) {
        Subscribe<geometry_msgs::PointStamped>(input.topic, queue);
      } else if (input.type == kPoseStampedType) {
        Subscribe<geometry_msgs::PoseStamped>(input.topic, queue);
      } else if (input.type == kRangeType) {
        Subscribe<sensor_msgs::Range>(input.topic, queue);
      } else if (input.type == kLaserScanType) {
        Subscribe<sensor_msgs::LaserScan>(input.topic, queue);
      } else if (input.type == kStringType) {
        Subscribe<std_msgs::String>(input.topic, queue);
      } else if (input.type == kFloat64ArrayType) {
        Subscribe<std_msgs::Float64MultiArray>(input.topic, queue);
      }
    }
    poll_ = nh_.createWallTimer(ros::WallDuration(0.1), [this](const auto&) {
      streamer_->Poll(BridgeStreamer::Clock::now());
    });
    // On stderr, unbuffered: whoever started the node can wait for it.
    std::fprintf(stderr, "wentwrong-ros-bridge: ready: %zu topics to %s\n",
                 subscribed_.size(), servers.c_str());
    return true;
  }

  void Shutdown() {
    if (streamer_ != nullptr) streamer_->Shutdown(5.0);
  }

 private:
  template <typename T>
  void Subscribe(const std::string& topic, int queue) {
    subscribed_.insert(topic);
    subscribers_.push_back(nh_.subscribe<T>(
        topic, queue,
        boost::function<void(const boost::shared_ptr<const T>&)>(
            [this, topic](const boost::shared_ptr<const T>& m) {
              RobotMessage message;
              if constexpr (std::is_same_v<T, std_msgs::String> ||
                            std::is_same_v<T, std_msgs::Float64MultiArray>) {
                message = FromRos(m->data, topic, ros::Time::now());
              } else {
                message = FromRos(*m, topic, ros::Time::now());
              }
              streamer_->Handle(message, BridgeStreamer::Clock::now());
            }),
        ros::VoidConstPtr(), ros::TransportHints().tcpNoDelay()));
  }

  ros::NodeHandle& nh_;
  ros::Publisher step_, identification_, status_;
  std::vector<ros::Subscriber> subscribers_;
  std::set<std::string> subscribed_;
  ros::WallTimer poll_;
  std::unique_ptr<BridgeStreamer> streamer_;
};

}  // namespace
}  // namespace wentwrong::ros_bridge

int main(int argc, char** argv) {
  ros::init(argc, argv, "wentwrong_bridge");
  ros::NodeHandle nh;
  ros::NodeHandle private_nh("~");
  wentwrong::ros_bridge::Node node(nh);
  if (!node.Init(private_nh)) return 1;
  ros::spin();
  node.Shutdown();
  return 0;
}
