<?xml version="1.0" encoding="UTF-8" ?>
<!--
  nnwarmstart's profile for running beside a stock ROS 2 system on the same machine: shared memory for
  data, plus UDPv4 restricted to the loopback interface (127.0.0.1) so that participants with Fast DDS's
  default transports on this machine discover it. Used with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST:
  discovery goes to 127.0.0.1 only and the listening sockets bind to 127.0.0.1.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>nnws_shm</transport_id>
        <type>SHM</type>
        <segment_size>4194304</segment_size>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>nnws_udp_loopback</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="nnws_localhost" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>nnws_shm</transport_id>
          <transport_id>nnws_udp_loopback</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
