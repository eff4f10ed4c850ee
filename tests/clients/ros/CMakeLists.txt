# The ROS bridge: its ROS-free core everywhere (sanitizer builds included);
# the node and the bag commands against a real rosmaster, rosbag and
# wentwrongd when ROS 1 was found (clients/ros/CMakeLists.txt).
ww_test(episode_assembler_test episode_assembler_test.cc
  LIBS wentwrong_ros_core)
