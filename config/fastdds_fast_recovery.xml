<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS profile for lossy links: reliable delivery recovers a lost sample in tens of milliseconds,
  not seconds.

  A reliable reader asks for a missing sample (ACKNACK) only when the writer's HEARTBEAT tells it what
  exists; Fast DDS sends one every 3 s by default, so a sample lost on the wire arrives up to ~3 s
  late, or a multiple of that when the repair is lost too. Here the heartbeat period is 50 ms and
  neither side waits before answering (nack response / heartbeat response delays 0 instead of 5 ms).
  Measured with benchmarks/lossy_latency.py (docs/reliability.md, "Lossy links").

  Use (Fast DDS 2.14, ROS 2 Jazzy's rmw_fastrtps_cpp):
    export FASTRTPS_DEFAULT_PROFILES_FILE=/path/to/fastdds_fast_recovery.xml
  (Fast DDS 3.x, from ROS 2 Kilted on, reads FASTDDS_DEFAULT_PROFILES_FILE), or
    scripts/launch_team.sh SCENARIO --fastdds-profile config/fastdds_fast_recovery.xml
  RMW_FASTRTPS_USE_QOS_FROM_XML is not needed: the ROS QoS of the team's topics (reliability,
  durability, history, depth) still comes from the code, and these timing settings are not ROS QoS,
  so rmw_fastrtps takes them from the default profiles below either way. The profiles contain only
  endpoint timing: transports, discovery and the publication mode stay as they were.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <data_writer profile_name="multiagent_ptc_fast_recovery_writer" is_default_profile="true">
      <times>
        <!-- first heartbeat soon after a reader matches (default 12 ms) -->
        <initialHeartbeatDelay><sec>0</sec><nanosec>5000000</nanosec></initialHeartbeatDelay>
        <!-- how often unacknowledged samples are announced (default 3 s) -->
        <heartbeatPeriod><sec>0</sec><nanosec>50000000</nanosec></heartbeatPeriod>
        <!-- resend at once when a reader reports a gap (default 5 ms) -->
        <nackResponseDelay><sec>0</sec><nanosec>0</nanosec></nackResponseDelay>
        <nackSupressionDuration><sec>0</sec><nanosec>0</nanosec></nackSupressionDuration>
      </times>
    </data_writer>
    <data_reader profile_name="multiagent_ptc_fast_recovery_reader" is_default_profile="true">
      <times>
        <!-- first acknack soon after a writer matches (default 70 ms) -->
        <initialAcknackDelay><sec>0</sec><nanosec>5000000</nanosec></initialAcknackDelay>
        <!-- answer a heartbeat that reveals a gap at once (default 5 ms) -->
        <heartbeatResponseDelay><sec>0</sec><nanosec>0</nanosec></heartbeatResponseDelay>
      </times>
    </data_reader>
  </profiles>
</dds>
