<?xml version="1.0" encoding="UTF-8" ?>
<!--
  fastdds.xml for ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST (environment.use_discovery_profile sets
  this file and SYSTEM_DEFAULT instead): rmw_fastrtps's own LOCALHOST adds a shared-memory
  transport to whatever a profile says, so this file does its localhost discovery itself, on
  UDPv4 alone: the loopback interface only, no multicast, 127.0.0.1 as initial peer for
  participant ids 0-31 (rmw_fastrtps's maxInitialPeersRange for LOCALHOST). The
  announcements and the reason for UDPv4 alone are fastdds.xml's.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>irb1200_udpv4_loopback</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
      <maxInitialPeersRange>32</maxInitialPeersRange>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="irb1200_participant" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>irb1200_udpv4_loopback</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
      <builtin>
        <!-- a unicast locator of its own keeps Fast DDS from adding its multicast one -->
        <metatrafficUnicastLocatorList>
          <locator><udpv4/></locator>
        </metatrafficUnicastLocatorList>
        <initialPeersList>
          <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
        </initialPeersList>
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
