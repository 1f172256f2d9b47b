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
