<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>flutter_bringup</name>
  <version>0.1.0</version>
  <description>Scenario files and the scenario runner of flutter-str (starts the node graph as separate processes).</description>
  <maintainer email="maintainers@flutter-str.dev">flutter-str maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>flutter_core</exec_depend>
  <exec_depend>flutter_analysis</exec_depend>
  <exec_depend>flutter_node_common</exec_depend>
  <exec_depend>flutter_plant_node</exec_depend>
  <exec_depend>flutter_str_node</exec_depend>
  <exec_depend>flutter_supervisor</exec_depend>
  <exec_depend>flutter_recorder</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
