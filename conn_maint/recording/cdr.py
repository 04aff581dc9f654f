"""A few fields read straight from CDR bytes (little endian, as rclpy and rosbags write them), so
the recorder can check every message of a run without building message objects (which cost it about
half its CPU). Only the fixed layouts the run's topics use; anything else is deserialised the usual
way.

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


def frame_id(data: bytes) -> str:
    return bytes(
        data[_ORIGIN + 12 : max(_header_end(data) - 1, _ORIGIN + 12)]
    ).decode()  # without the NUL


def _doubles(data: bytes, off: int, count: int) -> np.ndarray:
    if count and off + 8 * count > len(
        data
    ):  # an empty sequence has no padding to reach 8-byte alignment
        raise BadLayout(f"{len(data)} bytes, the layout needs {off + 8 * count}")
    return np.frombuffer(data, dtype="<f8", count=count, offset=off) if count else np.zeros(0)


def stamped_doubles(data: bytes, count: int) -> np.ndarray:
    """The ``count`` doubles after the header: Vector3Stamped 3, TwistStamped 6, PoseStamped 7."""
    return _doubles(data, _align(_header_end(data), 8), count)


def pose_array(data: bytes) -> np.ndarray:
    """geometry_msgs/PoseArray -> (n, 7): x, y, z, qx, qy, qz, qw of each pose."""
    off = _align(_header_end(data), 4)
    (n,) = _U32.unpack_from(data, off)
    return _doubles(data, _align(off + 4, 8), 7 * n).reshape(n, 7)


def float64(data: bytes) -> float:
    """std_msgs/Float64."""
    return float(_doubles(data, _ORIGIN, 1)[0])
