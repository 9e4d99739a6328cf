<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>h4_control</name>
  <version>0.1.0</version>
  <description>Controller of the H4 parallel robot as a ROS 2 node graph: a 1 kHz real-time controller (quintic trajectories, cascaded PID/PI control, model feedforward), a simulated direct-drive plant behind analog-style commands and encoder counts, the operator command line, an MCAP recorder and bag analysis.</description>
  <maintainer email="h4@example.org">h4 developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>h4_interfaces</exec_depend>
  <exec_depend>h4_kinematics</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
