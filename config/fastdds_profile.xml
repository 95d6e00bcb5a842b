<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile for vspeed_ros.
  * Shared memory with a 64 MB segment: the default 512 KB segment drops
    best-effort frames larger than 512 KB (a 1280x720 bgr8 frame is 2.7 MB).
  * UDPv4 restricted to the loopback interface, so discovery and data never
    leave this machine unless you edit this file (or point
    FASTRTPS_DEFAULT_PROFILES_FILE at a profile of your own).
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>vspeed_shm</transport_id>
      <type>SHM</type>
      <segment_size>67108864</segment_size>
      <maxMessageSize>16777216</maxMessageSize>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>vspeed_udp_loopback</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="vspeed_participant" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>vspeed_shm</transport_id>
        <transport_id>vspeed_udp_loopback</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
