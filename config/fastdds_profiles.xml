<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile of hydroservo_ros's nodes (hydroservo_ros/dds_profile.py): every node
  process points FASTRTPS_DEFAULT_PROFILES_FILE here unless that variable (or
  FASTDDS_DEFAULT_PROFILES_FILE) is set already. Only the participant discovery timing
  differs from Fast DDS' defaults; transports, QoS and everything else stay as ROS 2 sets
  them (FASTDDS_BUILTIN_TRANSPORTS still applies).

  Why: a process restarted after SIGKILL takes the killed one's shared-memory port, which
  the others still write into as the killed one's for a while (eProsima/Fast-DDS #4737);
  parts of discovery are sent again only with the periodic announcements, every 3 s by
  default: a controller killed and restarted next to can_bridge took its positions and
  reference 0.8 s to for ever after its start-up line. With announcements every 0.25 s it
  commanded again 0.20-0.59 s after it in 25 of 26 fault-suite runs, 1.61 s once
  (docs/can.md).
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="hydroservo_ros_participant" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <!-- 10 announcements 50 ms apart at start-up (default: 5, 100 ms) -->
          <initialAnnouncements>
            <count>10</count>
            <period><sec>0</sec><nanosec>50000000</nanosec></period>
          </initialAnnouncements>
          <!-- then one every 0.25 s (default 3 s) -->
          <leaseAnnouncement><sec>0</sec><nanosec>250000000</nanosec></leaseAnnouncement>
          <!-- a participant silent for 10 s is gone (default 20 s): a killed process's
               publishers leave the others' graphs sooner -->
          <leaseDuration><sec>10</sec><nanosec>0</nanosec></leaseDuration>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
