"""The mission's messages checked on the way in: every node reads the bytes it takes through
these, and drops (and counts, by reason) anything it must not use.

The mission's own types (``conn_maint_interfaces``: Packet, Inbox, Perception, Telemetry,
Progress) carry the run id in a field of their own; a node uses only its run's. The run id is
random per mission, chosen by the supervisor, so a recording played back into the domain or
another run sharing it is told apart; it is not a secret (see README, "What a domain id does not
protect"). ``/world/poses`` (geometry_msgs/PoseArray) carries none and is told apart by content
where it is read from DDS (the relay and the monitor check it against the packets and paths).
Stamps are sim time: step k at k dt.
"""

from __future__ import annotations

import math
import struct

import numpy as np
from builtin_interfaces.msg import Time

from ..errors import ConnMaintError
from ..recording import cdr, wire

FRAME = wire.FRAME


class BadMessage(ConnMaintError, ValueError):
    """A message this run must not use; ``reason`` is the counter it is filed under
    (REJECT_REASONS)."""

    def __init__(self, reason: str, detail: str = ""):
        super().__init__(f"{reason}: {detail}" if detail else reason)
        self.reason = reason


# Why a message was dropped; every node counts its rejections under these names (/diagnostics).
REJECT_REASONS = (
    "malformed",
    "non_finite",
    "unknown_robot",
    "foreign_run",
    "off_grid_stamp",
    "stale",
    "future",
    "duplicate",
    "from_failed_robot",
)
LAYOUT_ERRORS = (cdr.BadLayout, struct.error, ValueError)


def check_step(k: int, expected: int) -> None:
    """Lockstep: a node only ever uses messages of the step it is on."""
    if k < expected:
        raise BadMessage("stale", f"step {k} < {expected}")
    if k > expected:
        raise BadMessage("future", f"step {k} > {expected}")


def step_time(k: int, dt_ns: int) -> Time:
    t = k * dt_ns
    return Time(sec=t // 1_000_000_000, nanosec=t % 1_000_000_000)


def stamp_ns(stamp: Time) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def step_of_ns(t: int, dt_ns: int) -> int:
    k, rem = divmod(t, dt_ns)
    if rem or k < 0:
        raise BadMessage("off_grid_stamp", f"stamp {t} ns is not a step of dt = {dt_ns} ns")
    return k


def _decode(decode, data, run_id: str, what: str):
    try:
        return decode(data, run_id)
    except LAYOUT_ERRORS:
        raise BadMessage("malformed", f"{what} of {len(data)} bytes") from None


def _check_run(run_id: str, expected: str, what: str) -> None:
    if run_id != expected:
        raise BadMessage("foreign_run", f"{what} of run {run_id!r}, not {expected!r}")


def _check_robot(robot: int, expected: int | None, n_robots: int, what: str) -> None:
    if robot >= n_robots:
        raise BadMessage("unknown_robot", f"{what} of robot_{robot}")
    if expected is not None and robot != expected:
        raise BadMessage("unknown_robot", f"robot_{robot}'s {what} on robot_{expected}'s topic")


def _finite(what: str, scalars, array=None) -> None:
    """Every one of ``scalars`` and of ``array`` is finite."""
    if not all(map(math.isfinite, scalars)) or (
        array is not None and len(array) and not np.isfinite(array).all()
    ):
        raise BadMessage("non_finite", what)


# --- the radio
# -------------------------------------------------------------------------------------------


def parse_packet(data, n_robots: int, run_id: str, robot: int, dt_ns: int) -> wire.Packet:
    """Robot ``robot``'s packet of this run: well formed, finite, its seq the step of its
    stamp."""
    p = _decode(wire.decode_packet, data, run_id, "packet")
    _check_run(p.run_id, run_id, "packet")
    _check_robot(p.robot, robot, n_robots, "packet")
    _finite(f"packet of robot_{p.robot}", (p.nu, *p.z, *p.w, *p.position))
    if step_of_ns(p.t_ns, dt_ns) != p.seq:
        raise BadMessage("malformed", f"packet seq {p.seq} is not the step of its stamp")
    return p


def parse_inbox(data, n_robots: int, run_id: str, receiver: int, dt_ns: int):
    """(step, entries) of the relay's inbox for ``receiver`` in this run: well formed, finite,
    each sender a known robot other than the receiver, once, and no packet from after the
    tick."""
    m = _decode(wire.decode_inbox, data, run_id, "inbox")
    _check_run(m.run_id, run_id, "inbox")
    if m.receiver != receiver:
        raise BadMessage("malformed", f"inbox for robot_{m.receiver} on robot_{receiver}'s topic")
    k = step_of_ns(m.t_ns, dt_ns)
    e = m.entries
    if len(e):
        senders = e["sender"].tolist()
        if max(senders) >= n_robots:
            raise BadMessage("unknown_robot", "inbox lists a robot beyond the team")
        if receiver in senders or len(set(senders)) != len(senders):
            raise BadMessage("malformed", "inbox lists the receiver, or a sender twice")
        if int(e["seq"].max()) > k:
            raise BadMessage("malformed", "inbox holds a packet sent after its tick")
        _finite("inbox", (), wire.entry_floats(e))
    return k, e


# --- world and robots
# -------------------------------------------------------------------------------------------


def parse_perception(data, n_robots: int, run_id: str, robot: int, dt_ns: int):
    """(step, xy (2,), obstacles (n, 2)) of robot ``robot``'s perception in this run."""
    m = _decode(wire.decode_perception, data, run_id, "perception")
    _check_run(m.run_id, run_id, "perception")
    _check_robot(m.robot, robot, n_robots, "perception")
    _finite("perception", m.pose, m.obstacles)
    return step_of_ns(m.t_ns, dt_ns), np.array(m.pose[:2]), m.obstacles[:, :2]


def parse_telemetry(data, n_robots: int, run_id: str, robot: int, dt_ns: int):
    """(step, telemetry) of robot ``robot``'s telemetry in this run, finite, with a path."""
    m = _decode(wire.decode_telemetry, data, run_id, "telemetry")
    _check_run(m.run_id, run_id, "telemetry")
    _check_robot(m.robot, robot, n_robots, "telemetry")
    _finite("telemetry", (m.lambda2_estimate, *m.u_c, *m.u_c_filtered), m.path)
    if not len(m.path):
        raise BadMessage("malformed", f"telemetry of robot_{robot} without a path")
    return step_of_ns(m.t_ns, dt_ns), m


def parse_progress(data, run_id: str) -> wire.Progress | None:
    """The monitor's progress of this run, or None (another run's, or not ours)."""
    try:
        p = wire.decode_progress(data)
    except LAYOUT_ERRORS:
        return None
    return p if p.run_id == run_id and p.failures >= 0 else None


def raw_points(data: bytes, dt_ns: int, count: int | None = None) -> tuple[int, np.ndarray]:
    """(step, (n, 2) positions) of a serialised PoseArray; BadMessage unless well formed, of
    ``count`` poses (if given) and finite."""
    try:
        poses, t = cdr.pose_array(data), cdr.stamp_ns(data)
    except (cdr.BadLayout, struct.error):
        raise BadMessage("malformed", f"{len(data)} bytes") from None
    if count is not None and len(poses) != count:
        raise BadMessage("malformed", f"{len(poses)} poses, expected {count}")
    p = poses[:, :2]
    if not np.all(np.isfinite(p)):
        raise BadMessage("non_finite", "poses")
    return step_of_ns(t, dt_ns), p
