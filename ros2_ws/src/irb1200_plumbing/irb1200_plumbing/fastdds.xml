<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS participant defaults for the cell's nodes (used unless you set your own
  FASTRTPS_DEFAULT_PROFILES_FILE / FASTDDS_DEFAULT_PROFILES_FILE, or another RMW).

  Fast DDS announces a new participant 5 times in 0.5 s and then every 3 s. A whole graph
  started at once on a small machine brings its participants up over 1-2 s, and a pair whose
  announcement windows do not overlap found each other only at the next 3 s announcement,
  seconds late (docs/performance.md has the start-up times). Announcing for 3 s
  (30 times, every 100 ms) covers the start-up. Nothing else changes: QoS, transports
  (shared memory on one host), ROS_DOMAIN_ID and ROS_AUTOMATIC_DISCOVERY_RANGE still apply.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="irb1200_participant" is_default_profile="true">
    <rtps>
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
