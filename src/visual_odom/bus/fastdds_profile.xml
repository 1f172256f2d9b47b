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
    <participant profile_name="visual_odom_participant" is_default_profile="true">
      <rtps>
        <useBuiltinTransports>false</useBuiltinTransports>
        <userTransports>
          <transport_id>visual_odom_shm</transport_id>
          <transport_id>visual_odom_udp</transport_id>
        </userTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
