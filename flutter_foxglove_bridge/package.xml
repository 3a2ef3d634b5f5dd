<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>flutter_foxglove_bridge</name>
  <version>0.1.0</version>
  <description>Live view of flutter-str in Foxglove: a Foxglove WebSocket bridge forwarding raw CDR, services and parameters.</description>
  <maintainer email="maintainers@flutter-str.dev">flutter-str maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>flutter_msgs</exec_depend>
  <exec_depend>flutter_node_common</exec_depend>
  <exec_depend>flutter_recorder</exec_depend>
  <exec_depend>python3-foxglove-sdk-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
