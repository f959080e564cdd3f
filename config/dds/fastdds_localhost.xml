<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile for every process of this project (localhost).
  Loopback only: every receive socket binds 127.0.0.1 and no datagram leaves the host.

  Why not the built-in transports: their shared-memory segment is 512 kB, so camera images
  (0.6-0.9 MB) and clouds (5 MB) fall back to UDP with a 208 kB receive buffer and lose
  fragments under best-effort (sensor-data) QoS. A 16 MB segment plus 4 MB socket buffers
  delivered 100 % of 640x480 RGB-D at 10 Hz on this machine kind.
  leaseAnnouncement 0.5 s: a late-joining participant is discovered within about 0.6 s
  instead of waiting up to 3 s for the next announcement.
  env.sh selects this file; set FASTRTPS_DEFAULT_PROFILES_FILE yourself to override.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>contact_shm</transport_id>
        <type>SHM</type>
        <segment_size>16777216</segment_size>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>contact_udp</transport_id>
        <type>UDPv4</type>
        <sendBufferSize>4194304</sendBufferSize>
        <receiveBufferSize>4194304</receiveBufferSize>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="contact_localhost" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>contact_shm</transport_id>
          <transport_id>contact_udp</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
        <builtin>
          <discovery_config>
            <leaseAnnouncement>
              <sec>0</sec>
              <nanosec>500000000</nanosec>
            </leaseAnnouncement>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>
    <!--
      Response writers of every service (and of an action's goal, cancel and result services). Before it
      answers, rmw_fastrtps waits up to this writer's max_blocking_time for the client's response reader to be
      matched, and drops the response ("client will not receive response") when it is not: the Fast DDS
      default of 100 ms is shorter than discovery takes on a loaded 2-core machine, so a client that sent its
      request as soon as wait_for_service / wait_for_server returned lost the answer (an action goal accepted
      but never answered nor executed). 5 s covers discovery under load; the wait ends as soon as the reader
      is matched, and a client that has gone away is not waited for.
    -->
    <data_writer profile_name="service">
      <qos>
        <reliability>
          <kind>RELIABLE</kind>
          <max_blocking_time>
            <sec>5</sec>
            <nanosec>0</nanosec>
          </max_blocking_time>
        </reliability>
      </qos>
    </data_writer>
  </profiles>
</dds>
