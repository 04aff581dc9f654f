"""The standard messages the nodes read and write on their hot paths, straight from and into CDR
bytes (little endian, as rclpy and rosbags write them): geometry_msgs/PoseArray (world/poses) and
std_msgs/Float64 (monitor/lambda2), and the stamp of any stamped message. Building message objects
for each cost the recorder about half its CPU. The mission's own types are ``wire``'s.

Offsets: a 4-byte encapsulation header, then the payload, aligned relative to the payload's start.
A std_msgs/Header is stamp (int32 sec, uint32 nanosec) then frame_id (uint32 length incl. NUL,
bytes).
"""

from __future__ import annotations

import struct

import numpy as np

from ..errors import ConnMaintError

_ORIGIN = 4
_STAMP = struct.Struct("<iI")
_U32 = struct.Struct("<I")


class BadLayout(ConnMaintError, ValueError):
    """The bytes are too short for the layout they claim."""


def _align(off: int, n: int) -> int:
    return _ORIGIN + (off - _ORIGIN + n - 1) // n * n


def stamp_ns(data: bytes, off: int = _ORIGIN) -> int:
    sec, nsec = _STAMP.unpack_from(data, off)
    return sec * 1_000_000_000 + nsec


def _header_end(data: bytes) -> int:
    (length,) = _U32.unpack_from(data, _ORIGIN + 8)
    return _ORIGIN + 12 + length


def _doubles(data: bytes, off: int, count: int) -> np.ndarray:
    if count and off + 8 * count > len(
        data
    ):  # an empty sequence has no padding to reach 8-byte alignment
        raise BadLayout(f"{len(data)} bytes, the layout needs {off + 8 * count}")
    return np.frombuffer(data, dtype="<f8", count=count, offset=off) if count else np.zeros(0)


POSE_DOUBLES = 7  # geometry_msgs/Pose: x, y, z, qx, qy, qz, qw


def pose_array(data: bytes) -> np.ndarray:
    """geometry_msgs/PoseArray -> (n, 7): x, y, z, qx, qy, qz, qw of each pose."""
    off = _align(_header_end(data), 4)
    (n,) = _U32.unpack_from(data, off)
    return _doubles(data, _align(off + 4, 8), POSE_DOUBLES * n).reshape(n, POSE_DOUBLES)


def float64(data: bytes) -> float:
    """std_msgs/Float64."""
    return float(_doubles(data, _ORIGIN, 1)[0])


# --- writing: the same layouts, for the nodes' hot publishers (rclpy publishes bytes as they are)

_ENCAPSULATION = b"\x00\x01\x00\x00"  # CDR, little endian


def _header(t_ns: int, frame: str) -> bytearray:
    name = frame.encode() + b"\0"
    sec, nsec = divmod(t_ns, 1_000_000_000)
    return bytearray(_ENCAPSULATION + _STAMP.pack(sec, nsec) + _U32.pack(len(name)) + name)


def _pad(buf: bytearray, n: int) -> None:
    buf.extend(b"\0" * (_align(len(buf), n) - len(buf)))


def _planar_poses(xy: np.ndarray) -> np.ndarray:
    """(n, 7) poses at (x, y, 0) with the identity orientation."""
    poses = np.zeros((len(xy), POSE_DOUBLES))
    poses[:, :2] = xy
    poses[:, POSE_DOUBLES - 1] = 1.0  # qw
    return poses


def encode_pose_array(t_ns: int, frame: str, xy: np.ndarray) -> bytes:
    """geometry_msgs/PoseArray of planar positions ``xy (n, 2)``, as ``serialize_message``
    writes it."""
    buf = _header(t_ns, frame)
    _pad(buf, 4)
    buf += _U32.pack(len(xy))
    if len(xy):
        _pad(buf, 8)
        buf += _planar_poses(np.asarray(xy, dtype="<f8").reshape(-1, 2)).tobytes()
    return bytes(buf)


def encode_float64(x: float) -> bytes:
    """std_msgs/Float64."""
    return _ENCAPSULATION + struct.pack("<d", x)
