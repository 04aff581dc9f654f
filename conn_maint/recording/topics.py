"""Topic names, types and QoS shared by every recorder (batch simulator now, monitor node
later)."""

from __future__ import annotations

import numpy as np

from . import bag

QUEUE_DEPTH = (
    1000  # history depth of every run topic, batch recordings and distributed system alike
)
# The monitor's zstd-compressed bag takes about 350 bytes per robot and step (measured: N = 3 and
# 4, 1 and 4 MB for 500 and 2000 steps); this estimate, with a margin, is what a mission must find
# free on disk.
RUN_BYTES_PER_ROBOT_STEP = 400
RUN_BYTES_FIXED = 4 << 20  # chunk buffer, schemas, summary section
CLOCK = "/clock"
POSES = "/world/poses"
LAMBDA2 = "/monitor/lambda2"


SIM_BYTES_PER_ROBOT_SAMPLE = 120  # estimate, u^c, u^c filtered, a pose; zstd keeps it below this


def sim_record_bytes(robots: int, samples: int) -> int:
    """Expected size of a ``sim --out`` recording of ``samples`` recorded steps."""
    return RUN_BYTES_FIXED + SIM_BYTES_PER_ROBOT_SAMPLE * robots * samples


def run_bytes(robots: int, steps: int) -> int:
    """Expected size of a distributed run's recording."""
    return RUN_BYTES_FIXED + RUN_BYTES_PER_ROBOT_STEP * robots * (steps + 1)


def robot_topic(i: int, name: str) -> str:
    return f"/robot_{i}/{name}"


def layout(n_robots: int) -> list[tuple[str, str, bool]]:
    """(topic, type, reliable) of everything a run records."""
    out = [
        (CLOCK, "rosgraph_msgs/msg/Clock", True),
        (POSES, "geometry_msgs/msg/PoseArray", True),
        (LAMBDA2, "std_msgs/msg/Float64", True),
    ]
    for i in range(n_robots):
        out += [
            (robot_topic(i, "lambda2_estimate"), "std_msgs/msg/Float64", True),
            (robot_topic(i, "u_c"), "geometry_msgs/msg/Vector3Stamped", True),
            (robot_topic(i, "u_c_filtered"), "geometry_msgs/msg/Vector3Stamped", True),
        ]
    return out


def clock_msg(t_ns: int):
    return bag.msg("rosgraph_msgs/msg/Clock", clock=bag.stamp(t_ns))


def float_msg(x: float):
    return bag.msg("std_msgs/msg/Float64", data=float(x))


def vector_msg(t_ns: int, v) -> object:
    return bag.msg(
        "geometry_msgs/msg/Vector3Stamped",
        header=bag.header(t_ns),
        vector=bag.msg("geometry_msgs/msg/Vector3", x=float(v[0]), y=float(v[1]), z=0.0),
    )


def poses_msg(t_ns: int, positions: np.ndarray):
    """PoseArray in frame ``map``: pose i is robot i (planar, identity orientation)."""
    identity = bag.msg("geometry_msgs/msg/Quaternion", x=0.0, y=0.0, z=0.0, w=1.0)
    poses = [
        bag.msg(
            "geometry_msgs/msg/Pose",
            position=bag.msg("geometry_msgs/msg/Point", x=float(p[0]), y=float(p[1]), z=0.0),
            orientation=identity,
        )
        for p in positions
    ]
    return bag.msg("geometry_msgs/msg/PoseArray", header=bag.header(t_ns), poses=poses)
