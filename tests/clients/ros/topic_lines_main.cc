// A test tool of the bridge's tests: a ROS 1 node that writes every
// std_msgs/String message of the given topics to a file, one line each
// ("<topic> <data>"), flushed at once; or publishes one message.
//   ros_topic_lines --out FILE TOPIC...
//   ros_topic_lines --publish TOPIC DATA
// (The tests are C++20 and ROS 1's message headers need C++17, so they
// talk to ROS through this program and the ROS command line tools.)
#include <cstdio>
#include <string>
#include <vector>

#include "ros/ros.h"
#include "std_msgs/String.h"

int main(int argc, char** argv) {
  ros::init(argc, argv, "ros_topic_lines", ros::init_options::AnonymousName);
  if (argc >= 4 && std::string(argv[1]) == "--publish") {
    ros::NodeHandle nh;
    ros::Publisher pub = nh.advertise<std_msgs::String>(argv[2], 10, true);
    // Wait for a subscriber, so the message is not published to nobody.
    for (int i = 0; i < 100 && pub.getNumSubscribers() == 0; ++i) {
      ros::WallDuration(0.05).sleep();
    }
    std_msgs::String m;
    m.data = argv[3];
    pub.publish(m);
    ros::WallDuration(0.3).sleep();
    return pub.getNumSubscribers() > 0 ? 0 : 1;
  }
  if (argc < 4 || std::string(argv[1]) != "--out") {
    std::fprintf(stderr,
                 "usage: ros_topic_lines --out FILE TOPIC... | --publish "
                 "TOPIC DATA\n");
    return 2;
  }
  std::FILE* out = std::fopen(argv[2], "w");
  if (out == nullptr) return 1;
  ros::NodeHandle nh;
  std::vector<ros::Subscriber> subscribers;
  for (int i = 3; i < argc; ++i) {
    const std::string topic = argv[i];
    subscribers.push_back(nh.subscribe<std_msgs::String>(
        topic, 10000,
        boost::function<void(const std_msgs::String::ConstPtr&)>(
            [out, topic](const std_msgs::String::ConstPtr& m) {
              std::fprintf(out, "%s %s\n", topic.c_str(), m->data.c_str());
              std::fflush(out);
            })));
  }
  ros::spin();
  std::fclose(out);
  return 0;
}
