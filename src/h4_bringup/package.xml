<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>h4_bringup</name>
  <version>0.1.0</version>
  <description>Start-up of the H4 node graph: a launch file for native ROS 2 installs and a stand-alone launcher that starts, watches and stops the nodes as processes where ros2 launch is not available.</description>
  <maintainer email="h4@example.org">h4 developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>h4_control</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
