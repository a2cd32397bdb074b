<?xml version="1.0" encoding="UTF-8" ?>
<!--
  The Fast DDS profile a flexarm node loads when neither FASTRTPS_DEFAULT_PROFILES_FILE nor
  FASTDDS_DEFAULT_PROFILES_FILE is set (flexarm_sim.graph.init). It changes one setting of
  Fast DDS's defaults: a participant announces itself every 0.25 s instead of every 3 s.
  A node that starts is often found by the running ones only at their next periodic
  announcement (its initial ones go unanswered), which made every new process wait up to 3 s
  before its first service call or matched topic. rmw_fastrtps applies ROS_AUTOMATIC_DISCOVERY_RANGE
  on top of this profile as without it. Set FASTRTPS_DEFAULT_PROFILES_FILE to use your own profile.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <participant profile_name="flexarm_participant" is_default_profile="true">
      <rtps>
        <builtin>
          <discovery_config>
            <leaseAnnouncement>
              <sec>0</sec>
              <nanosec>250000000</nanosec>
            </leaseAnnouncement>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>
  </profiles>
</dds>
