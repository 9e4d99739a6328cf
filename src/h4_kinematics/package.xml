<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>h4_kinematics</name>
  <version>0.1.0</version>
  <description>Geometric models of the H4 parallel robot (Pierrot et al. 2001): inverse kinematics in the paper's two forms, the Jx/Jq Jacobians, Newton and all-mode forward kinematics, the 4:1 tool gear and workspace/conditioning maps. Pure Python and numpy, no ROS dependency.</description>
  <maintainer email="h4@example.org">h4 developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
