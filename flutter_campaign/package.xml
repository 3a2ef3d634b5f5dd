<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>flutter_campaign</name>
  <version>0.1.0</version>
  <description>Flight-envelope campaigns of flutter-str: a campaign file of factors and controllers, runs distributed with Dask, rows written incrementally to Parquet, resumable.</description>
  <maintainer email="maintainers@flutter-str.dev">flutter-str maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>flutter_core</exec_depend>
  <!-- SITL confirmation only (flutter_campaign.sitl, imported lazily): the batch path needs
       neither rclpy nor these. -->
  <exec_depend>flutter_bringup</exec_depend>
  <exec_depend>flutter_analysis</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- Not in rosdep's base keys; pinned in requirements.txt: dask, distributed, pyarrow, tqdm. -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
