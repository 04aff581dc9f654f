"""The Fast DDS transport profile of a mission's processes (written by the supervisor, read by
rmw_fastrtps through FASTRTPS_DEFAULT_PROFILES_FILE).

The recorder is the one reader allowed to lag: the world runs up to qos.BACKLOG +
qos.PROGRESS_EVERY steps ahead of it. Fast DDS's shared-memory transport queues what a reader has
not taken in a port of 512 descriptors by default; a monitor stopped for a second or two let
hundreds of samples per topic pile up, the port overflowed, and the samples dropped there were not
always resent (seen about one run in three with the monitor stopped for 2-5 s: the record waited
forever for one telemetry or pose message). The profile sizes the port and the writers' segments
for that backlog, so nothing is dropped in the first place, and keeps the port of a stopped
process healthy (a listener silent for a second was otherwise declared dead). Localhost only adds
an interface whitelist of the loopback to the UDP transport.
"""

from __future__ import annotations

from . import qos

SAMPLE_BYTES = 1024  # a generous size for one of the run's messages in a writer's segment
MIB = 1 << 20


def in_flight(n_robots: int, radio_steps: int) -> int:
    """How many samples can wait for the recorder at once: every per-tick topic (6 per robot and
    /clock, /world/poses, /world/robot_status, /diagnostics, /monitor/progress) times the ticks the
    world may run ahead of it."""
    topics = 6 * n_robots + 5
    ticks = (qos.BACKLOG + qos.PROGRESS_EVERY) // radio_steps + 2
    return topics * ticks


def profile_xml(n_robots: int, radio_steps: int, localhost: bool) -> str:
    """The XML profile: shared memory sized for ``in_flight`` twice over, then UDPv4."""
    samples = 2 * in_flight(n_robots, radio_steps)
    segment = min(max(16 * MIB, samples * SAMPLE_BYTES), 512 * MIB)
    loopback = "<interfaceWhiteList><address>127.0.0.1</address></interfaceWhiteList>"
    whitelist = loopback if localhost else ""
    return f"""<?xml version="1.0" encoding="UTF-8" ?>
<!-- conn_maint: the mission's transports (conn_maint/ros/dds.py) -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>conn_maint_shm</transport_id>
      <type>SHM</type>
      <segment_size>{segment}</segment_size>
      <port_queue_capacity>{samples}</port_queue_capacity>
      <healthy_check_timeout_ms>60000</healthy_check_timeout_ms>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>conn_maint_udp</transport_id>
      <type>UDPv4</type>
      {whitelist}
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="conn_maint_mission" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>conn_maint_shm</transport_id>
        <transport_id>conn_maint_udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
"""


PROFILE_ENV = "FASTRTPS_DEFAULT_PROFILES_FILE"  # the variable Fast DDS 2.x reads it from
