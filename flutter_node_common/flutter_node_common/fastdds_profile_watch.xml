<?xml version="1.0" encoding="UTF-8"?>
<!--
  The supervisor's Fast DDS settings (flutter_node_common.dds_profile): the graph's profile
  (fastdds_profile.xml, whose writer settings are repeated below) and one more setting.

  The participant announces itself every 0.1 s instead of every 3 s. A process that joins
  the domain learns of the supervisor from that announcement before it can tell it about its
  writers, so the intrusion watch sees a new publisher 0.1 s after it appears instead of
  0.3-0.7 s (measured here with an intruder started cold). It costs about 0.3 % of a core,
  which is why only the supervisor, the one that watches the graph, has it.

  The graph's profile:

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
    <participant profile_name="flutter_intrusion_watch" is_default_profile="true">
      <rtps>
        <builtin>
          <discovery_config>
            <leaseAnnouncement>
              <sec>0</sec>
              <nanosec>100000000</nanosec>
            </leaseAnnouncement>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>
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
