<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>flutter_analysis</name>
  <version>0.1.0</version>
  <description>Offline analysis of flutter-str runs: metrics, the paper's figures and a per-run report from bags, and re-drive of the STR core.</description>
  <maintainer email="maintainers@flutter-str.dev">flutter-str maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>flutter_core</exec_depend>
  <exec_depend>flutter_recorder</exec_depend>
  <!-- synth.py: the plant's command latch and the supervisor's watch (both rclpy-free) -->
  <exec_depend>flutter_plant_node</exec_depend>
  <exec_depend>flutter_supervisor</exec_depend>
  <exec_depend>python3-rosbags</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-numpy</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
