"""Message <-> array conversions. Only standard interfaces; every radio value is labelled by name.

Radio packet (``/robot_<i>/packet``, sensor_msgs/JointState): header.frame_id =
``robot_<i>/<run_id>`` (sender and run), header.stamp = sim time of step k, name = PACKET_FIELDS,
position = their values (``seq`` = k; x, y where the robot is at k, which the relay checks
/world/poses against).

Inbox (``/robot_<i>/inbox``, sensor_msgs/JointState): header.frame_id = ``relay/<run_id>``,
header.stamp = step k, name = ``robot_<j>/<field>`` for every neighbour j in range and
INBOX_FIELDS, position = values; ``arrived`` is 1 where j's nu came through and 0 where the radio
lost it, ``nu`` is the value as received (noise included; 0 where lost). The relay is the radio
only: what a robot makes of a lost value is its receiver policy's business (``core.receivers``).

Telemetry (``/robot_<i>/telemetry``, sensor_msgs/JointState): header.frame_id =
``robot_<i>/<run_id>``, header.stamp = the tick, name = TELEMETRY_FIELDS (the robot's estimate of
lambda2, its raw and its filtered u^c), position = their values; one message per robot and tick.

The run id (random per mission, chosen by the supervisor) lets a node tell its own run's radio
traffic from a recording played back into the domain or another run sharing it; it is not a secret
(see README, "What can and cannot be guaranteed").
"""

from __future__ import annotations

import struct

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import (
    Point,
    Pose,
    PoseArray,
    PoseStamped,
    Quaternion,
    Vector3Stamped,
)
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from ..errors import ConnMaintError
from ..recording import cdr, topics

PACKET_FIELDS = ("seq", "nu", "z1", "z2", "w1", "w2", "x", "y")
INBOX_FIELDS = topics.INBOX_FIELDS
TELEMETRY_FIELDS = topics.TELEMETRY_FIELDS
FRAME = "map"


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


def frame(sender: str, run_id: str) -> str:
    return f"{sender}/{run_id}" if run_id else sender


def check_frame(frame_id: str, sender: str, run_id: str) -> None:
    if frame_id != frame(sender, run_id):
        raise BadMessage("foreign_run", f"frame_id {frame_id!r} != {frame(sender, run_id)!r}")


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


def step_of(stamp: Time, dt_ns: int) -> int:
    return step_of_ns(stamp_ns(stamp), dt_ns)


def step_of_ns(t: int, dt_ns: int) -> int:
    k, rem = divmod(t, dt_ns)
    if rem:
        raise BadMessage("off_grid_stamp", f"stamp {t} ns is not a multiple of dt = {dt_ns} ns")
    return k


# --- radio
# -------------------------------------------------------------------------------------------


def packet(i: int, k: int, dt_ns: int, nu: float, z, w, run_id: str = "", *, xy) -> JointState:
    m = JointState()
    m.header.stamp = step_time(k, dt_ns)
    m.header.frame_id = frame(f"robot_{i}", run_id)
    m.name = list(PACKET_FIELDS)
    m.position = [float(k), float(nu), *map(float, (*z[:2], *w[:2], *xy[:2]))]
    return m


def parse_packet(m: JointState, n_robots: int, run_id: str = "") -> tuple[int, int, np.ndarray]:
    """(sender, seq, values[nu, z1, z2, w1, w2, x, y]); raises BadMessage unless the packet is well
    formed, from a robot of this run, finite, and its seq is the step of its stamp."""
    if list(m.name) != list(PACKET_FIELDS) or len(m.position) != len(PACKET_FIELDS):
        raise BadMessage("malformed", f"packet fields {list(m.name)} != {list(PACKET_FIELDS)}")
    sender_name = m.header.frame_id.split("/", 1)[0]
    sender = _robot_id(sender_name, n_robots)
    check_frame(m.header.frame_id, sender_name, run_id)
    vals = np.asarray(m.position, dtype=float)
    if not np.all(np.isfinite(vals)):
        raise BadMessage("non_finite", f"packet from robot_{sender}")
    return sender, int(vals[0]), vals[1:]


def telemetry(i: int, k: int, dt_ns: int, values, run_id: str = "") -> JointState:
    """Robot i's telemetry at tick k: ``values`` in TELEMETRY_FIELDS order."""
    m = JointState()
    m.header.stamp = step_time(k, dt_ns)
    m.header.frame_id = frame(f"robot_{i}", run_id)
    m.name = list(TELEMETRY_FIELDS)
    m.position = [float(x) for x in values]
    return m


def parse_telemetry(m, sender: str, run_id: str | None) -> np.ndarray:
    """The values (TELEMETRY_FIELDS order) of a telemetry message from ``sender`` of this run
    (``run_id`` None: from a recording, which holds only its run's); BadMessage unless laid out
    as ``telemetry`` writes it."""
    if run_id is not None:
        check_frame(m.header.frame_id, sender, run_id)
    if list(m.name) != list(TELEMETRY_FIELDS) or len(m.position) != len(TELEMETRY_FIELDS):
        raise BadMessage("malformed", f"telemetry fields {list(m.name)}")
    return np.asarray(m.position, dtype=float)


def inbox(k: int, dt_ns: int, senders, rows: np.ndarray, run_id: str = "") -> JointState:
    """``rows (m, len(INBOX_FIELDS))`` for neighbours ``senders``."""
    m = JointState()
    m.header.stamp = step_time(k, dt_ns)
    m.header.frame_id = frame("relay", run_id)
    m.name = [f"robot_{j}/{f}" for j in senders for f in INBOX_FIELDS]
    m.position = rows.reshape(-1).tolist()
    return m


def parse_inbox(m: JointState, n_robots: int, run_id: str = ""):
    """(senders (m,), rows (m, len(INBOX_FIELDS))); raises BadMessage unless it comes from this
    run's relay, is laid out as ``inbox`` writes it, names each known robot at most once, and is
    finite."""
    check_frame(m.header.frame_id, "relay", run_id)
    f = len(INBOX_FIELDS)
    if len(m.name) != len(m.position) or len(m.name) % f:
        raise BadMessage(
            "malformed", f"inbox holds {len(m.name)} names for {len(m.position)} values"
        )
    senders = [_robot_id(name.split("/", 1)[0], n_robots) for name in m.name[::f]]
    expected = [f"robot_{j}/{field}" for j in senders for field in INBOX_FIELDS]
    if list(m.name) != expected or len(set(senders)) != len(senders):
        raise BadMessage(
            "malformed",
            "inbox names are not robot_<j>/<field> in INBOX_FIELDS order, once per robot",
        )
    rows = np.asarray(m.position, dtype=float).reshape(-1, f)
    if not np.all(np.isfinite(rows)):
        raise BadMessage("non_finite", "inbox")
    return np.asarray(senders, dtype=int), rows


def _robot_id(name: str, n_robots: int) -> int:
    if not name.startswith("robot_") or not name[6:].isdigit() or int(name[6:]) >= n_robots:
        raise BadMessage("unknown_robot", repr(name))
    return int(name[6:])


# --- world
# -------------------------------------------------------------------------------------------


def _pose(x: float, y: float) -> Pose:
    return Pose(position=Point(x=float(x), y=float(y), z=0.0), orientation=Quaternion(w=1.0))


def pose_array(k: int, dt_ns: int, points: np.ndarray) -> PoseArray:
    m = PoseArray()
    m.header.stamp = step_time(k, dt_ns)
    m.header.frame_id = FRAME
    m.poses = [_pose(x, y) for x, y in points]
    return m


def raw_stamped_xy(data: bytes, doubles: int, dt_ns: int) -> tuple[int, np.ndarray]:
    """(step, the first two doubles) of serialised PoseStamped (7 doubles) or Vector3Stamped (3),
    read without building the message (the hot subscriptions take raw bytes); BadMessage unless
    well formed and finite."""
    try:
        values, t = cdr.stamped_doubles(data, doubles), cdr.stamp_ns(data)
    except (cdr.BadLayout, struct.error):
        raise BadMessage("malformed", f"{len(data)} bytes") from None
    return step_of_ns(t, dt_ns), finite_xy(values[0], values[1])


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


def finite_xy(x: float, y: float) -> np.ndarray:
    v = np.array([x, y])
    if not np.all(np.isfinite(v)):
        raise BadMessage("non_finite", f"({x}, {y})")
    return v


def pose_stamped(k: int, dt_ns: int, xy) -> PoseStamped:
    m = PoseStamped()
    m.header.stamp = step_time(k, dt_ns)
    m.header.frame_id = FRAME
    m.pose = _pose(*xy)
    return m


def vector(k: int, dt_ns: int, v) -> Vector3Stamped:
    m = Vector3Stamped()
    m.header.stamp = step_time(k, dt_ns)
    m.header.frame_id = FRAME
    m.vector.x, m.vector.y = float(v[0]), float(v[1])
    return m


def scalar(x: float) -> Float64:
    return Float64(data=float(x))
