"""Topic names and layouts of what the batch simulator records (``sim --out``), in the layout of
the distributed system's record."""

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
        out.append((robot_topic(i, "telemetry"), "sensor_msgs/msg/JointState", True))
    return out


def clock_msg(t_ns: int):
    return bag.msg("rosgraph_msgs/msg/Clock", clock=bag.stamp(t_ns))


def float_msg(x: float):
    return bag.msg("std_msgs/msg/Float64", data=float(x))


# An inbox row per neighbour (ros.messages.inbox): the send step of the packet held, whether its nu
# arrived (1) or was lost (0), nu as received (noise included; 0 where lost), nu as sent, the clean
# consensus variables and the neighbour's true position.
INBOX_FIELDS = ("seq", "arrived", "nu", "nu_sent", "z1", "z2", "w1", "w2", "x", "y")

# sensor_msgs/JointState of a robot's estimate, raw and filtered u^c (ros.messages.telemetry)
TELEMETRY_FIELDS = ("lambda2_estimate", "u_c_x", "u_c_y", "u_c_filtered_x", "u_c_filtered_y")


def telemetry_msg(t_ns: int, i: int, estimate: float, u_c, u_c_filtered, run_id: str = ""):
    """Robot i's telemetry at ``t_ns``, as its node publishes it."""
    return bag.msg(
        "sensor_msgs/msg/JointState",
        header=bag.header(t_ns, f"robot_{i}/{run_id}" if run_id else f"robot_{i}"),
        name=list(TELEMETRY_FIELDS),
        position=np.array([estimate, *u_c[:2], *u_c_filtered[:2]], dtype=float),
        velocity=np.zeros(0),
        effort=np.zeros(0),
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
