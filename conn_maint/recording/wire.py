"""The mission's own messages (``conn_maint_interfaces``) as CDR bytes, written and read without
ROS and without building message objects: the nodes' hot paths publish and take raw bytes
(rclpy's message objects cost several times more per message; test_wire's note).

The layouts are those of the package's ``.msg`` files, in XCDR1 little endian as rclpy and rosbags
write them: a 4-byte encapsulation header, then each field aligned to its size (at most 8)
relative to the payload's start; a string is its length (with the NUL) and its bytes; a sequence
its length, then (if not empty) its elements aligned. test_wire checks every message against
rclpy's own serialisation both ways.
"""

from __future__ import annotations

import functools
import struct
from typing import NamedTuple

import numpy as np

from .cdr import BadLayout

_ENCAPSULATION = b"\x00\x01\x00\x00"  # CDR, little endian
_ORIGIN = 4
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
_F64 = struct.Struct("<d")
_STAMP = struct.Struct("<iI")
FRAME = "map"

# InboxEntry: it starts with a uint64, so every entry starts 8-aligned and has a fixed stride.
ENTRY = np.dtype(
    {
        "names": ["seq", "sender", "arrived", "nu", "nu_sent", "z", "w", "position"],
        "formats": ["<u8", "<u4", "u1", "<f8", "<f8", ("<f8", 2), ("<f8", 2), ("<f8", 3)],
        "offsets": [0, 8, 12, 16, 24, 32, 48, 64],
        "itemsize": 88,
    }
)


ENTRY_FLOATS = 9  # nu, nu_sent, z (2), w (2), position (3): contiguous from "nu" on


def entry_floats(entries: np.ndarray) -> np.ndarray:
    """(m, 9) view of every float of the entries (for one finiteness check)."""
    return np.lib.stride_tricks.as_strided(
        entries["nu"],
        shape=(len(entries), ENTRY_FLOATS),
        strides=(ENTRY.itemsize, 8),
        writeable=False,
    )


class _Reader:
    """A cursor over one message's bytes."""

    def __init__(self, data):
        self.data = memoryview(data).cast("B") if not isinstance(data, bytes) else data
        if len(self.data) < _ORIGIN or bytes(self.data[:2]) != _ENCAPSULATION[:2]:
            raise BadLayout("not little-endian CDR")
        self.off = _ORIGIN

    def _take(self, n: int, size: int) -> int:
        self.off = _ORIGIN + (self.off - _ORIGIN + n - 1) // n * n
        at = self.off
        if at + size > len(self.data):
            raise BadLayout(f"{len(self.data)} bytes, the layout needs {at + size}")
        self.off += size
        return at

    def u32(self) -> int:
        return _U32.unpack_from(self.data, self._take(4, 4))[0]

    def u64(self) -> int:
        return _U64.unpack_from(self.data, self._take(8, 8))[0]

    def f64(self) -> float:
        return _F64.unpack_from(self.data, self._take(8, 8))[0]

    def boolean(self) -> bool:
        return self.data[self._take(1, 1)] != 0

    def string(self) -> str:
        n = self.u32()
        if n == 0:
            raise BadLayout("a string of length 0 (no NUL)")
        at = self._take(1, n)
        return bytes(self.data[at : at + n - 1]).decode("utf-8", errors="replace")

    def doubles(self, count: int) -> np.ndarray:
        if not count:
            return np.zeros(0)
        at = self._take(8, 8 * count)
        return np.frombuffer(self.data, "<f8", count, at)

    def points(self) -> np.ndarray:
        """A geometry_msgs/Point[] as (n, 3)."""
        n = self.u32()
        return self.doubles(3 * n).reshape(n, 3)

    def entries(self) -> np.ndarray:
        n = self.u32()
        if not n:
            return np.zeros(0, ENTRY)
        at = self._take(8, ENTRY.itemsize * n)
        return np.frombuffer(self.data, ENTRY, n, at)

    def header(self) -> tuple[int, str]:
        sec, nsec = _STAMP.unpack_from(self.data, self._take(4, 8))
        return sec * 1_000_000_000 + nsec, self.string()

    def end(self) -> None:
        if len(self.data) - self.off >= 4:  # XCDR1 may pad the payload to a multiple of 4
            raise BadLayout(f"{len(self.data) - self.off} bytes after the message")


class _Writer:
    def __init__(self):
        self.buf = bytearray(_ENCAPSULATION)

    def _pad(self, n: int) -> None:
        self.buf.extend(b"\0" * (-(len(self.buf) - _ORIGIN) % n))

    def u32(self, v: int) -> None:
        self._pad(4)
        self.buf += _U32.pack(v)

    def u64(self, v: int) -> None:
        self._pad(8)
        self.buf += _U64.pack(v)

    def f64(self, v: float) -> None:
        self._pad(8)
        self.buf += _F64.pack(v)

    def boolean(self, v: bool) -> None:
        self.buf.append(1 if v else 0)

    def string(self, s: str) -> None:
        raw = s.encode() + b"\0"
        self.u32(len(raw))
        self.buf += raw

    def doubles(self, a) -> None:
        a = np.asarray(a, dtype="<f8")
        if a.size:
            self._pad(8)
            self.buf += a.tobytes()

    def points(self, xy) -> None:
        """(n, 2) or (n, 3) positions as geometry_msgs/Point[] (z = 0 for planar ones)."""
        a = np.asarray(xy, dtype="<f8")
        self.u32(len(a))
        if len(a):
            self.doubles(a if a.shape[1] == 3 else _with_z(a))

    def entries(self, rows: np.ndarray) -> None:
        self.u32(len(rows))
        if len(rows):
            self._pad(8)
            self.buf += np.ascontiguousarray(rows, ENTRY).tobytes()

    def header(self, t_ns: int, frame: str = FRAME) -> None:
        sec, nsec = divmod(int(t_ns), 1_000_000_000)
        self._pad(4)
        self.buf += _STAMP.pack(sec, nsec)
        self.string(frame)

    def bytes(self) -> bytes:
        return bytes(self.buf)


def _with_z(xy: np.ndarray) -> np.ndarray:
    out = np.zeros((len(xy), 3))
    out[:, :2] = xy[:, :2]
    return out


def _point(xy) -> np.ndarray:
    return np.array([xy[0], xy[1], 0.0])


# --- the fast path: a run's messages, whose header and run id are the same every time
# -------------------------------------------------------------------------------------------
#
# The fixed part of a message (stamp, frame "map", the run id, then its fixed-size fields, up to
# the length of its one sequence) has the same layout for every message of a run: one struct,
# packed and unpacked in one call. A message whose bytes do not start as the run's do (another
# run's, another frame, damage) takes the general path above.


class _Fixed(NamedTuple):
    struct: struct.Struct  # stamp (sec, nsec), the constant bytes, the fields
    const: bytes  # frame_id and run_id as CDR strings
    end: int  # payload offset after the fixed part
    pad: int  # padding before an 8-aligned sequence's first element


@functools.cache
def _fixed(run_id: str, fields: str) -> _Fixed:
    frame = FRAME.encode() + b"\0"
    rid = run_id.encode() + b"\0"
    const = _U32.pack(len(frame)) + frame + b"\0" * (-len(frame) % 4)
    const += _U32.pack(len(rid)) + rid
    fmt, off = f"<iI{len(const)}s", _STAMP.size + len(const)
    for kind in fields:
        size = struct.calcsize(kind)
        fmt += "x" * (-off % size) + kind
        off += -off % size + size
    return _Fixed(struct.Struct(fmt), const, off, -off % 8)


def _pack(fixed: _Fixed, t_ns: int, *values) -> bytes:
    sec, nsec = divmod(int(t_ns), 1_000_000_000)
    return _ENCAPSULATION + fixed.struct.pack(sec, nsec, fixed.const, *values)


def _unpack(fixed: _Fixed, data) -> tuple | None:
    """(t_ns, fields...) when ``data`` starts as this run's messages do, else None."""
    n = len(fixed.const)
    if (
        len(data) < _ORIGIN + fixed.end
        or data[12 : 12 + n] != fixed.const
        or data[:2] != _ENCAPSULATION[:2]
    ):
        return None
    sec, nsec, _, *values = fixed.struct.unpack_from(data, _ORIGIN)
    return (sec * 1_000_000_000 + nsec, *values)


def _sequence(fixed: _Fixed, data, count: int, dtype, width: int = 1) -> np.ndarray | None:
    """The sequence after the fixed part (``count`` elements of ``dtype``, ``width`` each), or
    None when the bytes do not hold exactly that."""
    at = _ORIGIN + fixed.end + (fixed.pad if count else 0)
    size = np.dtype(dtype).itemsize * count * width
    if not 0 <= len(data) - at - size < 4:
        return None
    out = np.frombuffer(data, dtype, count * width, at)
    return out.reshape(count, width) if width > 1 else out


def _tail(fixed: _Fixed, array: np.ndarray) -> bytes:
    return b"\0" * fixed.pad + array.tobytes() if len(array) else b""


# --- Packet
# -------------------------------------------------------------------------------------------


class Packet(NamedTuple):
    t_ns: int
    run_id: str
    seq: int
    robot: int
    nu: float
    z: tuple[float, float]
    w: tuple[float, float]
    position: tuple[float, float, float]


PACKET = "QI" + "d" * 8  # seq, robot, nu, z, w, position


def encode_packet(t_ns: int, run_id: str, seq: int, robot: int, nu: float, z, w, xy) -> bytes:
    fixed = _fixed(run_id, PACKET)
    return _pack(fixed, t_ns, seq, robot, nu, z[0], z[1], w[0], w[1], xy[0], xy[1], 0.0)


def decode_packet(data, run_id: str = "") -> Packet:
    """The packet in ``data``; ``run_id``: the run expected (its messages take the fast path)."""
    got = _unpack(_fixed(run_id, PACKET), data)
    if got is not None and len(data) - _ORIGIN - _fixed(run_id, PACKET).end < 4:
        t, seq, robot, nu, z0, z1, w0, w1, x, y, zz = got
        return Packet(t, run_id, seq, robot, nu, (z0, z1), (w0, w1), (x, y, zz))
    r = _Reader(data)
    t_ns, _ = r.header()
    rid, seq, robot, nu = r.string(), r.u64(), r.u32(), r.f64()
    z, w, position = tuple(r.doubles(2)), tuple(r.doubles(2)), tuple(r.doubles(3))
    r.end()
    return Packet(t_ns, rid, seq, robot, nu, z, w, position)


# --- Inbox
# -------------------------------------------------------------------------------------------


class Inbox(NamedTuple):
    t_ns: int
    run_id: str
    receiver: int
    entries: np.ndarray  # (m,) of ENTRY


INBOX = "II"  # receiver, the number of entries


def inbox_entries(count: int) -> np.ndarray:
    """An empty (zeroed) array of ``count`` inbox entries to fill."""
    return np.zeros(count, ENTRY)


def encode_inbox(t_ns: int, run_id: str, receiver: int, entries: np.ndarray) -> bytes:
    fixed = _fixed(run_id, INBOX)
    rows = np.ascontiguousarray(entries, ENTRY)
    return _pack(fixed, t_ns, receiver, len(rows)) + _tail(fixed, rows)


def decode_inbox(data, run_id: str = "") -> Inbox:
    fixed = _fixed(run_id, INBOX)
    got = _unpack(fixed, data)
    if got is not None:
        entries = _sequence(fixed, data, got[2], ENTRY)
        if entries is not None:
            return Inbox(got[0], run_id, got[1], entries)
    r = _Reader(data)
    t_ns, _ = r.header()
    rid, receiver, entries = r.string(), r.u32(), r.entries()
    r.end()
    return Inbox(t_ns, rid, receiver, entries)


# --- Perception
# -------------------------------------------------------------------------------------------


class Perception(NamedTuple):
    t_ns: int
    run_id: str
    robot: int
    pose: tuple  # (7,): x, y, z, qx, qy, qz, qw
    obstacles: np.ndarray  # (n, 3)


PERCEPTION = "I" + "d" * 7 + "I"  # robot, pose, the number of obstacles


def encode_perception(t_ns: int, run_id: str, robot: int, xy, obstacles) -> bytes:
    fixed = _fixed(run_id, PERCEPTION)
    points = _as_points(obstacles)
    # planar, identity orientation
    head = _pack(fixed, t_ns, robot, xy[0], xy[1], 0.0, 0.0, 0.0, 0.0, 1.0, len(points))
    return head + _tail(fixed, points)


def decode_perception(data, run_id: str = "") -> Perception:
    fixed = _fixed(run_id, PERCEPTION)
    got = _unpack(fixed, data)
    if got is not None:
        obstacles = _sequence(fixed, data, got[-1], "<f8", 3)
        if obstacles is not None:
            return Perception(got[0], run_id, got[1], tuple(got[2:9]), obstacles)
    r = _Reader(data)
    t_ns, _ = r.header()
    rid, robot, pose, obstacles = r.string(), r.u32(), tuple(r.doubles(7)), r.points()
    r.end()
    return Perception(t_ns, rid, robot, pose, obstacles)


# --- Telemetry
# -------------------------------------------------------------------------------------------


class Telemetry(NamedTuple):
    t_ns: int
    run_id: str
    robot: int
    lambda2_estimate: float
    u_c: tuple  # (3,)
    u_c_filtered: tuple  # (3,)
    path: np.ndarray  # (M + 1, 3), or (1, 3) at the last step


TELEMETRY = "I" + "d" * 7 + "I"  # robot, estimate, u_c, u_c_filtered, the number of points


def encode_telemetry(
    t_ns: int, run_id: str, robot: int, estimate: float, u_c, u_c_filtered, path
) -> bytes:
    fixed = _fixed(run_id, TELEMETRY)
    points = _as_points(path)
    uc, uf = (u_c[0], u_c[1], 0.0), (u_c_filtered[0], u_c_filtered[1], 0.0)
    return _pack(fixed, t_ns, robot, estimate, *uc, *uf, len(points)) + _tail(fixed, points)


def decode_telemetry(data, run_id: str = "") -> Telemetry:
    fixed = _fixed(run_id, TELEMETRY)
    got = _unpack(fixed, data)
    if got is not None:
        path = _sequence(fixed, data, got[-1], "<f8", 3)
        if path is not None:
            return Telemetry(
                got[0], run_id, got[1], got[2], tuple(got[3:6]), tuple(got[6:9]), path
            )
    r = _Reader(data)
    t_ns, _ = r.header()
    rid, robot, estimate = r.string(), r.u32(), r.f64()
    u_c, u_f, path = tuple(r.doubles(3)), tuple(r.doubles(3)), r.points()
    r.end()
    return Telemetry(t_ns, rid, robot, estimate, u_c, u_f, path)


def _as_points(xy) -> np.ndarray:
    """(n, 2) or (n, 3) positions as the (n, 3) doubles of geometry_msgs/Point[] (z = 0)."""
    a = np.asarray(xy, dtype="<f8")
    if not len(a):
        return np.zeros((0, 3))
    return np.ascontiguousarray(a) if a.shape[1] == 3 else _with_z(a)


# --- Progress
# -------------------------------------------------------------------------------------------


class Progress(NamedTuple):
    t_ns: int
    run_id: str
    step: int  # the last step whose lambda2 the monitor recorded
    steps: int
    lambda2: float  # at that step (NaN before the first)
    failures: int  # robot failures the monitor has seen


def encode_progress(
    t_ns: int, run_id: str, step: int, steps: int, lambda2: float, failures: int
) -> bytes:
    out = _Writer()
    out.header(t_ns)
    out.string(run_id)
    out.u64(step)
    out.u64(steps)
    out.f64(lambda2)
    out.u32(failures)
    return out.bytes()


def decode_progress(data) -> Progress:
    r = _Reader(data)
    t_ns, _ = r.header()
    p = Progress(t_ns, r.string(), r.u64(), r.u64(), r.f64(), r.u32())
    r.end()
    return p
