<?xml version="1.0" encoding="UTF-8" ?>
<!-- hazard run's Fast DDS profile: announce a new participant 30 times, 100 ms apart, instead
     of Fast DDS's default 5 announcements, so three nodes and the monitor that start together
     discover each other in ~0.1-0.2 s rather than waiting for the next 3 s period. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="hazard_run_participant" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <initialAnnouncements>
            <count>30</count>
            <period>
              <sec>0</sec>
              <nanosec>100000000</nanosec>
            </period>
          </initialAnnouncements>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
