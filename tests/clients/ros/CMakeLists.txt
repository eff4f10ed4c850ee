# The ROS bridge: its ROS-free core everywhere (sanitizer builds included);
# the node and the bag commands against a real rosmaster, rosbag and
# wentwrongd when ROS 1 was found (clients/ros/CMakeLists.txt).
ww_test(episode_assembler_test episode_assembler_test.cc
  LIBS wentwrong_ros_core)
find_package(nlohmann_json 3 REQUIRED)
if(TARGET wentwrong-ros-bridge)
  # The tests talk to ROS through processes: ROS 1's message headers need
  # C++17, the tests are C++20.
  add_executable(ros_topic_lines topic_lines_main.cc)
  target_link_libraries(ros_topic_lines PRIVATE wentwrong_ros1)
  set_target_properties(ros_topic_lines PROPERTIES CXX_STANDARD 17
    RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
  add_library(wentwrong_ros_test_util ros_test_util.cc)
  target_link_libraries(wentwrong_ros_test_util PUBLIC absl::status absl::statusor
    PRIVATE absl::strings)
  ww_test(ros_bridge_test ros_bridge_test.cc
    LIBS wentwrong_ros_test_util wentwrong_client wentwrong_test_models
         nlohmann_json::nlohmann_json)
  target_compile_options(ros_bridge_test PRIVATE -Wno-maybe-uninitialized)
  add_dependencies(ros_bridge_test ros_topic_lines wentwrong wentwrongd
                   wentwrong-ros-bridge)
  ww_test(rosbag_import_test rosbag_import_test.cc
    LIBS wentwrong_data nlohmann_json::nlohmann_json absl::strings)
  add_dependencies(rosbag_import_test wentwrong)
endif()
