"""Topic names of a mission and the layout of what the batch simulator records (``sim --out``),
in the layout of the distributed system's record.

Names are relative to the team's namespace (``qualify``), but for /clock and /diagnostics, which
are global by convention. A recording holds the fully qualified names it was made with; its
``conn_maint`` metadata records the namespace (``/`` by default).
"""

from __future__ import annotations

import numpy as np

from . import bag, interfaces

QUEUE_DEPTH = (
    1000  # history depth of every run topic, batch recordings and distributed system alike
)
# What a mission must find free on disk: the monitor's zstd-compressed record takes per robot and
# radio tick about RUN_BYTES_PER_ROBOT_TICK plus its path's points, and per step its lambda2
# (measured 2026-12-22: N = 5, 20 s at a 10 ms radio, 4.6 MB; N = 3, 0.1 s, one tick per step,
# 0.1 MB); RUN_BYTES_MARGIN over that.
RUN_BYTES_PER_ROBOT_TICK = 300
RUN_BYTES_PER_PATH_POINT = 12
RUN_BYTES_PER_STEP = 20
RUN_BYTES_MARGIN = 1.3
RUN_BYTES_FIXED = 4 << 20  # chunk buffer, schemas, summary section
CLOCK = "/clock"
POSES = "world/poses"
LAMBDA2 = "monitor/lambda2"
MARKERS = "viz/markers"
TELEMETRY = interfaces.typename("Telemetry")
ROOT = "/"


SIM_BYTES_PER_ROBOT_SAMPLE = 120  # estimate, u^c, u^c filtered, a pose; zstd keeps it below this


def sim_record_bytes(robots: int, samples: int) -> int:
    """Expected size of a ``sim --out`` recording of ``samples`` recorded steps."""
    return RUN_BYTES_FIXED + SIM_BYTES_PER_ROBOT_SAMPLE * robots * samples


def run_bytes(cfg) -> int:
    """Expected size of a distributed run's recording (a little above what it takes)."""
    ticks = cfg.steps // cfg.radio_steps + 1
    per_tick = RUN_BYTES_PER_ROBOT_TICK + RUN_BYTES_PER_PATH_POINT * (cfg.radio_steps + 1)
    body = ticks * cfg.robots * per_tick + (cfg.steps + 1) * RUN_BYTES_PER_STEP
    return RUN_BYTES_FIXED + int(RUN_BYTES_MARGIN * body)


def robot_topic(i: int, name: str) -> str:
    return f"robot_{i}/{name}"


def qualify(name: str, namespace: str = ROOT) -> str:
    """The fully qualified name of ``name`` in ``namespace`` (absolute names stay as they are)."""
    if name.startswith("/"):
        return name
    return f"{namespace.rstrip('/')}/{name}"


def layout(n_robots: int, namespace: str = ROOT) -> list[tuple[str, str, bool]]:
    """(topic, type, reliable) of everything a ``sim --out`` recording holds."""
    out = [
        (CLOCK, "rosgraph_msgs/msg/Clock", True),
        (qualify(POSES, namespace), "geometry_msgs/msg/PoseArray", True),
        (qualify(LAMBDA2, namespace), "std_msgs/msg/Float64", True),
    ]
    for i in range(n_robots):
        out.append((qualify(robot_topic(i, "telemetry"), namespace), TELEMETRY, True))
    return out


def clock_msg(t_ns: int):
    return bag.msg("rosgraph_msgs/msg/Clock", clock=bag.stamp(t_ns))


def float_msg(x: float):
    return bag.msg("std_msgs/msg/Float64", data=float(x))


def _vector(v):
    return bag.msg("geometry_msgs/msg/Vector3", x=float(v[0]), y=float(v[1]), z=0.0)


def _point(p):
    return bag.msg("geometry_msgs/msg/Point", x=float(p[0]), y=float(p[1]), z=0.0)


def telemetry_msg(t_ns: int, i: int, estimate: float, u_c, u_c_filtered, path, run_id: str = ""):
    """Robot i's telemetry at ``t_ns``, as its node publishes it (``path``: its positions from
    the tick on)."""
    return bag.msg(
        TELEMETRY,
        header=bag.header(t_ns),
        run_id=run_id,
        robot=i,
        lambda2_estimate=float(estimate),
        u_c=_vector(u_c),
        u_c_filtered=_vector(u_c_filtered),
        path=[_point(p) for p in np.asarray(path).reshape(-1, 2)],
    )


def poses_msg(t_ns: int, positions: np.ndarray):
    """PoseArray in frame ``map``: pose i is robot i (planar, identity orientation)."""
    identity = bag.msg("geometry_msgs/msg/Quaternion", x=0.0, y=0.0, z=0.0, w=1.0)
    poses = [
        bag.msg("geometry_msgs/msg/Pose", position=_point(p), orientation=identity)
        for p in positions
    ]
    return bag.msg("geometry_msgs/msg/PoseArray", header=bag.header(t_ns), poses=poses)
