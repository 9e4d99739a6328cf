<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile of every h4 process (env.sh and the launcher point
  FASTRTPS_DEFAULT_PROFILES_FILE here unless it is set already).

  Discovery: participants announce themselves every 0.5 s (Fast DDS's default is 3 s)
  and ten times at 0.1 s when they start (default five). A pair of participants that missed
  each other's first announcements otherwise found each other up to 3 s later, and the first
  message one then sends to the other's shared-memory port opens that port: an old port whose
  listener is idle can make that open sleep 333 ms with the sender's participant blocked (the
  1 kHz loops stopped; doc/realtime.md, "Fast DDS's shared-memory ports"). Found within the
  first second, ports are new and the open does not wait.

  The transports stay rmw_fastrtps's for ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST.

  Writers: reliable writers send a heartbeat every 10 ms while data is unacknowledged: each
  acknowledgement then covers about 10 samples of a 1 kHz topic. With the default period an
  acknowledgement covered hundreds, and processing it under the writer's lock took 2-3 ms, which
  the 1 kHz loop's next publish waited for (a recorder's reliable readers stalled both loops
  about every 0.8 s; doc/realtime.md).
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="h4_participant" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <leaseAnnouncement><sec>0</sec><nanosec>500000000</nanosec></leaseAnnouncement>
          <initialAnnouncements>
            <count>10</count>
            <period><sec>0</sec><nanosec>100000000</nanosec></period>
          </initialAnnouncements>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
  <data_writer profile_name="h4_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>10000000</nanosec></heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
