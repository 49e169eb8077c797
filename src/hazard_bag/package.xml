<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hazard_bag</name>
  <version>0.1.0</version>
  <description>MCAP bags of the hazard-guidance graph, written the way rosbag2 (Jazzy) writes them
    so that ros2 bag and Foxglove open them: a recorder node, a player node, bag info, export
    to CSV/NPZ, and the paper report (PNG figures and report.md) drawn from bags.</description>
  <maintainer email="dev@hazard-guidance.invalid">hazard-guidance developers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>hazard_core</exec_depend>
  <exec_depend>hazard_msgs_py</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- The PyPI package mcap (with zstandard and lz4) has no rosdep key of its own; rosdep's
       mcap-ros2-support key (a pip key, rosdistro rosdep/python.yaml) installs it as its
       dependency. requirements.txt pins both. -->
  <exec_depend>mcap-ros2-support</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
