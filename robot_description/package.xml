<?xml version="1.0"?>
<package format="3">
  <name>kneedesign_description</name>
  <version>0.1.0</version>
  <description>ANYmal C with knee wheels and a tilted shin (xacro), rendered by kneedesign without ROS.</description>
  <maintainer email="kneedesign@example.org">kneedesign</maintainer>
  <license>BSD-3-Clause</license>
  <buildtool_depend>ament_cmake</buildtool_depend>
  <exec_depend>xacro</exec_depend>
  <export><build_type>ament_cmake</build_type></export>
</package>
