"""Message <-> array conversions. Only standard interfaces; every radio value is labelled by name.

Radio packet (``/robot_<i>/packet``, sensor_msgs/JointState): header.frame_id = ``robot_<i>`` (sender),
header.stamp = sim time of step k, name = PACKET_FIELDS, position = their values (``seq`` = k).

Inbox (``/robot_<i>/inbox``, sensor_msgs/JointState): header.frame_id = ``relay``, header.stamp = step k,
name = ``robot_<j>/<field>`` for every neighbour j and INBOX_FIELDS, position = values; ``nu`` is the
value as received through the channel, ``usable`` is 0 where the receiver's policy drops the link.
"""

from __future__ import annotations

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, Pose, PoseArray, PoseStamped, Quaternion, TwistStamped, Vector3Stamped
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

PACKET_FIELDS = ("seq", "nu", "z1", "z2", "w1", "w2")
INBOX_FIELDS = ("seq", "nu", "usable", "z1", "z2", "w1", "w2", "x", "y")
FRAME = "map"


class BadMessage(ValueError):
    """A message that does not have the layout this run expects."""


def step_time(k: int, dt_ns: int) -> Time:
    t = k * dt_ns
    return Time(sec=t // 1_000_000_000, nanosec=t % 1_000_000_000)


def stamp_ns(stamp: Time) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def step_of(stamp: Time, dt_ns: int) -> int:
    t = stamp_ns(stamp)
    k, rem = divmod(t, dt_ns)
    if rem:
        raise BadMessage(f"stamp {t} ns is not a multiple of dt = {dt_ns} ns")
    return k


# --- radio -------------------------------------------------------------------------------------------

def packet(i: int, k: int, dt_ns: int, nu: float, z, w) -> JointState:
    m = JointState()
    m.header.stamp = step_time(k, dt_ns)
    m.header.frame_id = f"robot_{i}"
    m.name = list(PACKET_FIELDS)
    m.position = [float(k), float(nu), float(z[0]), float(z[1]), float(w[0]), float(w[1])]
    return m


def parse_packet(m: JointState, n_robots: int) -> tuple[int, int, np.ndarray]:
    """(sender, seq, values[nu, z1, z2, w1, w2]); raises BadMessage on a wrong layout."""
    if list(m.name) != list(PACKET_FIELDS) or len(m.position) != len(PACKET_FIELDS):
        raise BadMessage(f"packet fields {list(m.name)} != {list(PACKET_FIELDS)}")
    sender = _robot_id(m.header.frame_id, n_robots)
    vals = np.asarray(m.position, dtype=float)
    if not np.all(np.isfinite(vals)):
        raise BadMessage(f"packet from robot_{sender} holds a non-finite value")
    return sender, int(vals[0]), vals[1:]


def inbox(k: int, dt_ns: int, senders, rows: np.ndarray) -> JointState:
    """``rows (m, len(INBOX_FIELDS))`` for neighbours ``senders``."""
    m = JointState()
    m.header.stamp = step_time(k, dt_ns)
    m.header.frame_id = "relay"
    m.name = [f"robot_{j}/{f}" for j in senders for f in INBOX_FIELDS]
    m.position = rows.reshape(-1).tolist()
    return m


def parse_inbox(m: JointState, n_robots: int):
    """(senders (m,), rows (m, len(INBOX_FIELDS)))."""
    f = len(INBOX_FIELDS)
    if len(m.name) != len(m.position) or len(m.name) % f:
        raise BadMessage(f"inbox holds {len(m.name)} names for {len(m.position)} values")
    rows = np.asarray(m.position, dtype=float).reshape(-1, f)
    senders = [_robot_id(name.split("/", 1)[0], n_robots) for name in m.name[::f]]
    if not np.all(np.isfinite(rows)):
        raise BadMessage("inbox holds a non-finite value")
    return np.asarray(senders, dtype=int), rows


def _robot_id(frame: str, n_robots: int) -> int:
    if not frame.startswith("robot_") or not frame[6:].isdigit() or int(frame[6:]) >= n_robots:
        raise BadMessage(f"unknown robot id {frame!r}")
    return int(frame[6:])


# --- world -------------------------------------------------------------------------------------------

def _pose(x: float, y: float) -> Pose:
    return Pose(position=Point(x=float(x), y=float(y), z=0.0), orientation=Quaternion(w=1.0))


def pose_array(k: int, dt_ns: int, points: np.ndarray) -> PoseArray:
    m = PoseArray()
    m.header.stamp = step_time(k, dt_ns)
    m.header.frame_id = FRAME
    m.poses = [_pose(x, y) for x, y in points]
    return m


def points_of(m: PoseArray) -> np.ndarray:
    return np.array([[p.position.x, p.position.y] for p in m.poses], dtype=float).reshape(-1, 2)


def pose_stamped(k: int, dt_ns: int, xy) -> PoseStamped:
    m = PoseStamped()
    m.header.stamp = step_time(k, dt_ns)
    m.header.frame_id = FRAME
    m.pose = _pose(*xy)
    return m


def twist(k: int, dt_ns: int, v) -> TwistStamped:
    m = TwistStamped()
    m.header.stamp = step_time(k, dt_ns)
    m.header.frame_id = FRAME
    m.twist.linear.x, m.twist.linear.y = float(v[0]), float(v[1])
    return m


def vector(k: int, dt_ns: int, v) -> Vector3Stamped:
    m = Vector3Stamped()
    m.header.stamp = step_time(k, dt_ns)
    m.header.frame_id = FRAME
    m.vector.x, m.vector.y = float(v[0]), float(v[1])
    return m


def scalar(x: float) -> Float64:
    return Float64(data=float(x))
