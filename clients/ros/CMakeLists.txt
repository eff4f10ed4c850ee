# The ROS bridge (docs/ros.md). core/ knows no ROS type and is always built;
# node/ (wentwrong-ros-bridge) and bag/ (the rosbag commands of `wentwrong`)
# build when Debian's ROS 1 packages are found (scripts/install-deps.sh
# installs them) and WENTWRONG_ROS is on.
find_package(nlohmann_json 3 REQUIRED)
add_library(wentwrong_ros_core
  core/mapping.cc
  core/robot_message.cc
  core/episode_assembler.cc
  core/bridge_streamer.cc)
target_link_libraries(wentwrong_ros_core
  PUBLIC wentwrong_client wentwrong_service_proto absl::status absl::statusor
  PRIVATE nlohmann_json::nlohmann_json absl::strings Threads::Threads)

# Debian's ROS 1 (Noetic's 1.15-1.16 packages): roscpp has a pkg-config
# file; rosbag's needs pluginlib's, which Debian does not ship, so its
# headers and libraries are found one by one, with the folders of the ROS 2
# utilities that Debian's pluginlib and class_loader headers include.
if(NOT WENTWRONG_ROS)
  return()
endif()
find_package(PkgConfig)
if(PkgConfig_FOUND)
  pkg_check_modules(ROSCPP IMPORTED_TARGET roscpp)
endif()
find_path(WENTWRONG_ROSBAG_INCLUDE rosbag/bag.h)
find_path(WENTWRONG_SENSOR_MSGS_INCLUDE sensor_msgs/JointState.h)
find_path(WENTWRONG_GEOMETRY_MSGS_INCLUDE geometry_msgs/WrenchStamped.h)
find_path(WENTWRONG_STD_MSGS_INCLUDE std_msgs/String.h)
set(ros_libs rosbag rosbag_storage roscpp_serialization rostime cpp_common
    console_bridge boost_filesystem)
set(ros_lib_paths "")
set(ros_found ${ROSCPP_FOUND})
foreach(lib ${ros_libs})
  find_library(WENTWRONG_LIB_${lib} ${lib})
  if(NOT WENTWRONG_LIB_${lib})
    set(ros_found FALSE)
  endif()
  list(APPEND ros_lib_paths ${WENTWRONG_LIB_${lib}})
endforeach()
foreach(dir WENTWRONG_ROSBAG_INCLUDE WENTWRONG_SENSOR_MSGS_INCLUDE
            WENTWRONG_GEOMETRY_MSGS_INCLUDE WENTWRONG_STD_MSGS_INCLUDE)
  if(NOT ${dir})
    set(ros_found FALSE)
  endif()
endforeach()
foreach(sub pluginlib class_loader rcpputils rcutils ament_index_cpp)
  if(NOT EXISTS /usr/include/${sub})
    set(ros_found FALSE)
  endif()
endforeach()
if(NOT ros_found)
  message(STATUS "ROS 1 not found: wentwrong-ros-bridge and the rosbag "
                 "commands are not built (scripts/install-deps.sh installs it)")
  set(WENTWRONG_ROS_FOUND OFF PARENT_SCOPE)
  return()
endif()
message(STATUS "ROS 1 found: building wentwrong-ros-bridge and the rosbag commands")
set(WENTWRONG_ROS_FOUND ON PARENT_SCOPE)

# The ROS headers and libraries as one interface target; SYSTEM so that
# their warnings are not ours.
add_library(wentwrong_ros1 INTERFACE)
target_include_directories(wentwrong_ros1 SYSTEM INTERFACE
  /usr/include/pluginlib /usr/include/class_loader /usr/include/rcpputils
  /usr/include/rcutils /usr/include/ament_index_cpp)
target_link_libraries(wentwrong_ros1 INTERFACE PkgConfig::ROSCPP ${ros_lib_paths})

# ROS 1 messages to and from the core's RobotMessage, and bags of episodes
# (C++17, below); the import's data set (fusion, labels) without ROS headers.
add_library(wentwrong_ros_bag
  node/ros_messages.cc
  bag/bag_export.cc
  bag/bag_read.cc)
target_link_libraries(wentwrong_ros_bag
  PUBLIC wentwrong_ros_core wentwrong_ros1 wentwrong_data
  PRIVATE wentwrong_client nlohmann_json::nlohmann_json absl::strings)
add_library(wentwrong_ros_import bag/bag_import.cc)
target_link_libraries(wentwrong_ros_import
  PUBLIC wentwrong_ros_bag
  PRIVATE wentwrong_fusion wentwrong_model_files absl::strings)

add_executable(wentwrong-ros-bridge node/bridge_main.cc)
target_link_libraries(wentwrong-ros-bridge PRIVATE wentwrong_ros_bag
  wentwrong_ros1 absl::strings)
# ROS 1's generated messages use std::allocator<void>::rebind, which C++20
# removed: what includes ROS headers is compiled as C++17.
set_target_properties(wentwrong_ros_bag wentwrong-ros-bridge
  PROPERTIES CXX_STANDARD 17)
