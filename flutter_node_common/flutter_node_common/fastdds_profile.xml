<?xml version="1.0" encoding="UTF-8"?>
<!--
  The graph's Fast DDS settings (flutter_node_common.dds_profile).

  Only the reliable writers' heartbeat period differs from Fast DDS's default. A reliable
  reader acknowledges, and asks for what it missed, when a heartbeat arrives; at the default
  3 s a node that ends waited about 2 s for its readers' acknowledgements, and samples that a
  reader under load had to have resent were lost when the writer's process exited first (a
  bag short of 87 of 401 sensor samples). At 0.1 s a node's last samples are acknowledged in
  tens of milliseconds, and a lost sample is repaired within a tenth of a second.
  The ROS QoS of every entity still comes from the code (rmw_fastrtps applies it on top).
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <data_writer profile_name="flutter_graph_writer" is_default_profile="true">
      <times>
        <heartbeatPeriod>
          <sec>0</sec>
          <nanosec>100000000</nanosec>
        </heartbeatPeriod>
      </times>
    </data_writer>
  </profiles>
</dds>
