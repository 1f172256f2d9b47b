<?xml version="1.0" encoding="UTF-8"?>
<!-- visual_odom's Fast DDS profile: a shared-memory segment (32 MB) large enough for the history of
     several 1.4 MB frame writers, so frames between processes on this host are one memcpy; UDPv4 stays on so
     nodes on other hosts still connect. -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>visual_odom_shm</transport_id>
        <type>SHM</type>
        <segment_size>33554432</segment_size>
        <maxMessageSize>8388608</maxMessageSize>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>visual_odom_udp</transport_id>
        <type>UDPv4</type>
      </transport_descriptor>
    </transport_descriptors>
    <!-- Readers allocate a sample's buffer when it comes and free it when it is taken (DYNAMIC): with
         rmw_fastrtps's default (PREALLOCATED_WITH_REALLOC) every reader kept buffers as large as the
         largest message it ever got, and a node publishing 8000×8000 debug images left the runtime
         hundreds of MB larger for good. Writers keep rmw_fastrtps's defaults. -->
    <data_reader profile_name="visual_odom_reader" is_default_profile="true">
      <historyMemoryPolicy>DYNAMIC</historyMemoryPolicy>
    </data_reader>
    <data_writer profile_name="visual_odom_writer" is_default_profile="true">
      <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
      <qos>
        <publishMode>
          <kind>SYNCHRONOUS</kind>
        </publishMode>
      </qos>
    </data_writer>
    <!-- Discovery announcements: a new participant announces itself 20 times 50 ms apart (Fast DDS:
         5 times 100 ms), then every 0.5 s (Fast DDS: 3 s). With Fast DDS's own, a student process that
         missed the exchange at its start waited for the next announcement: in 13 of 40 evals of a
         `grade` with 2 jobs its readers matched the runtime's writers 3 s late (0.1-0.2 s otherwise);
         with the burst alone, 0 of 20; with both, 0 of 16 (and 0.5 s is the most a miss can cost).
         On this host an announcement is a few hundred bytes. -->
    <participant profile_name="visual_odom_participant" is_default_profile="true">
      <rtps>
        <builtin>
          <discovery_config>
            <initialAnnouncements>
              <count>20</count>
              <period>
                <sec>0</sec>
                <nanosec>50000000</nanosec>
              </period>
            </initialAnnouncements>
            <leaseAnnouncement>
              <sec>0</sec>
              <nanosec>500000000</nanosec>
            </leaseAnnouncement>
          </discovery_config>
        </builtin>
        <useBuiltinTransports>false</useBuiltinTransports>
        <userTransports>
          <transport_id>visual_odom_shm</transport_id>
          <transport_id>visual_odom_udp</transport_id>
        </userTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
