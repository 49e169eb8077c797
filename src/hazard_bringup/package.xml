<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hazard_bringup</name>
  <version>0.1.0</version>
  <description>hazard run: starts the plant, observer and guidance nodes as processes and reports the study</description>
  <maintainer email="dev@hazard-guidance.invalid">hazard-guidance developers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>hazard_core</exec_depend>
  <exec_depend>hazard_msgs_py</exec_depend>
  <exec_depend>hazard_plant</exec_depend>
  <exec_depend>hazard_observer</exec_depend>
  <exec_depend>hazard_guidance</exec_depend>
  <exec_depend>hazard_bag</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
