<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hazard_observer</name>
  <version>0.1.0</version>
  <description>The Galerkin Luenberger estimator of hazard-guidance as a ROS 2 node</description>
  <maintainer email="dev@hazard-guidance.invalid">hazard-guidance developers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>hazard_core</exec_depend>
  <exec_depend>hazard_msgs_py</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
