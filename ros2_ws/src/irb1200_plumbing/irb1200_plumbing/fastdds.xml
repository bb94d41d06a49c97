<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS participant defaults for the cell's nodes (used unless you set your own
  FASTRTPS_DEFAULT_PROFILES_FILE / FASTDDS_DEFAULT_PROFILES_FILE, or another RMW);
  environment.use_discovery_profile takes fastdds_localhost.xml instead under
  ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST.

  Announcements: Fast DDS announces a new participant 5 times in 0.5 s and then every 3 s. A
  whole graph started at once on a small machine brings its participants up over 1-2 s, and a
  pair whose announcement windows do not overlap found each other only at the next 3 s
  announcement, seconds late (docs/performance.md has the start-up times). Announcing for
  3 s (30 times, every 100 ms) covers the start-up.

  Transport: UDPv4 alone, no shared memory. A node restarted after a SIGKILL takes its dead
  predecessor's participant id and so its shared-memory port, while the others still hold
  the dead participant (20 s lease); now and then a live writer's data then never reaches
  the new reader, for good (docs/performance.md, "Restarts"). QoS, ROS_DOMAIN_ID and the
  discovery range still apply.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>irb1200_udpv4</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="irb1200_participant" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>irb1200_udpv4</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
      <builtin>
        <discovery_config>
          <initialAnnouncements>
            <count>30</count>
            <period><nanosec>100000000</nanosec></period>
          </initialAnnouncements>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
