<?xml version="1.0" encoding="UTF-8" ?>
<!--
  nnwarmstart's default Fast DDS profile: the shared-memory transport only.
  No UDP or TCP transport exists, so no participant that loads it sends or receives an IP packet:
  discovery and data both go through shared memory, and only processes on this machine that load a
  profile with a shared-memory transport and no builtin transports (this one) see each other.
  Loaded through FASTRTPS_DEFAULT_PROFILES_FILE / FASTDDS_DEFAULT_PROFILES_FILE with
  ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT (docs/ros.md says why not LOCALHOST).
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>nnws_shm</transport_id>
        <type>SHM</type>
        <!-- 4 MiB segments: a 0.05 m map of 64 m x 64 m (1.6 MB) fits one segment -->
        <segment_size>4194304</segment_size>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="nnws_shm_only" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>nnws_shm</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
