<?xml version="1.0"?>
<package format="2">
  <name>wentwrong</name>
  <version>0.1.0</version>
  <description>wentwrong-ros-bridge: a robot's topics to wentwrongd, its verdicts back</description>
  <maintainer email="wentwrong@localhost">wentwrong</maintainer>
  <license>Apache-2.0</license>
  <buildtool_depend>catkin</buildtool_depend>
</package>
