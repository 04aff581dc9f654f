"""The Fast DDS transport profile of a mission's processes (written by the supervisor, read by
rmw_fastrtps through FASTRTPS_DEFAULT_PROFILES_FILE).

UDPv4 only, no shared memory. With rmw_fastrtps's own localhost transports (shared memory, then
UDP) about one mission in two that started right after numba's cache was built failed discovery
for the whole minute of start-up: a participant matched a peer's readers while the peer never
matched its writers (the world saw the relay, the relay never saw the world). The same loop
(`bench/fresh_cache_starts.sh`: an empty cache, the warm-up, a mission with obstacles in range;
test_compiled_once runs it once) started 6 missions of 6 over UDP on the loopback, against 1 of 3
the same hour with shared memory.
A message costs rclpy 60-170 us either way; the transport adds a few.

Localhost only is the profile's: the loopback as the only interface, discovery locator and initial
peer (announced to ``peers_range`` participant ids), no multicast. The socket buffers hold the
backlog the recorder may have (the world runs up to qos.BACKLOG + qos.PROGRESS_EVERY steps ahead
of it); what overflows them is resent by the reliable protocol.
"""

from __future__ import annotations

import os

from . import qos

SAMPLE_BYTES = 1024  # a generous size for one of the run's messages in a writer's segment
MIB = 1 << 20


def in_flight(n_robots: int, radio_steps: int) -> int:
    """How many samples can wait for the recorder at once: every per-tick topic (4 per robot and
    /clock, world/poses, world/robot_status, /diagnostics, monitor/progress) times the ticks the
    world may run ahead of it."""
    topics = 4 * n_robots + 5
    ticks = (qos.BACKLOG + qos.PROGRESS_EVERY) // radio_steps + 2
    return topics * ticks


PEERS_SPARE = 16  # participant ids beyond the mission's own: ros2 tools, Foxglove, a bridge


def peers_range(n_robots: int) -> int:
    """How many participant ids a localhost participant announces itself to: the mission's (one per
    robot, world, relay, monitor, supervisor) and PEERS_SPARE more for the tools that inspect
    it."""
    return n_robots + 4 + PEERS_SPARE


def profile_xml(n_robots: int, radio_steps: int, localhost: bool) -> str:
    """The XML profile: UDPv4 only (see the module's docstring), with socket buffers for the
    recorder's backlog; localhost only adds the loopback whitelist, the loopback as the only
    discovery locator and initial peer, and no multicast."""
    buffer = min(max(4 * MIB, in_flight(n_robots, radio_steps) * SAMPLE_BYTES), 64 * MIB)
    loopback = "<udpv4><address>127.0.0.1</address></udpv4>"
    whitelist = "<interfaceWhiteList><address>127.0.0.1</address></interfaceWhiteList>"
    builtin = f"""
      <builtin>
        <metatrafficUnicastLocatorList><locator>{loopback}</locator></metatrafficUnicastLocatorList>
        <initialPeersList><locator>{loopback}</locator></initialPeersList>
      </builtin>
      <defaultUnicastLocatorList><locator>{loopback}</locator></defaultUnicastLocatorList>"""
    return f"""<?xml version="1.0" encoding="UTF-8" ?>
<!-- conn_maint: the mission's transports (conn_maint/ros/dds.py) -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>conn_maint_udp</transport_id>
      <type>UDPv4</type>
      <sendBufferSize>{buffer}</sendBufferSize>
      <receiveBufferSize>{buffer}</receiveBufferSize>
      <maxInitialPeersRange>{peers_range(n_robots)}</maxInitialPeersRange>
      {whitelist if localhost else ""}
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="conn_maint_mission" is_default_profile="true">
    <rtps>{builtin if localhost else ""}
      <userTransports>
        <transport_id>conn_maint_udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
"""


PROFILE_ENV = "FASTRTPS_DEFAULT_PROFILES_FILE"  # the variable Fast DDS 2.x reads it from


def write_profile(directory, n_robots: int, radio_steps: int, localhost: bool) -> dict[str, str]:
    """Write the profile to ``directory``/fastdds.xml; returns ``profile_env`` of it."""
    path = os.path.join(directory, "fastdds.xml")
    with open(path, "w") as fh:
        fh.write(profile_xml(n_robots, radio_steps, localhost))
    return profile_env(path, localhost)


def profile_env(path, localhost: bool) -> dict[str, str]:
    """The variables that make a process use the profile at ``path``. Localhost only is then the
    profile's (SYSTEM_DEFAULT): rmw_fastrtps's own LOCALHOST range would add its shared-memory
    transport back."""
    env = {PROFILE_ENV: str(path)}
    if localhost:
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SYSTEM_DEFAULT"
    return env


TOOL_PEERS = 12  # a tool's localhost participant announces itself to 32 ids, as rmw_fastrtps does


def tool_profile_env(directory: str) -> dict[str, str]:
    """For a process that is not a mission (``conn-maint replay``): the missions' transport, in
    the discovery range the user set, written to ``directory``; nothing when the user gave a
    profile or a range other than LOCALHOST or the default (SUBNET). A tool on UDP only is
    reached by the user's ros2 tools over UDP, so the pair never depends on shared memory."""
    if os.environ.get(PROFILE_ENV):
        return {}
    wanted = os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "") or "SUBNET"
    if wanted not in ("LOCALHOST", "SUBNET"):
        return {}
    return write_profile(directory, TOOL_PEERS, 1, localhost=wanted == "LOCALHOST")
