"""Every topic of a run: name, type, QoS and publisher. The monitor records exactly these."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseArray, PoseStamped, Vector3Stamped
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, String
from visualization_msgs.msg import MarkerArray

from ..recording import health
from . import qos

READY = "/conn_maint/ready"
START = "/conn_maint/start"
PROGRESS = "/monitor/progress"
MARKERS = "/viz/markers"


# The handshake: each node announces "<fully qualified name> run=<run id>" on READY (latched) once
# its publishers have matched; the supervisor then sends "start run=<run id>" on START.


def ready_data(node: str, run_id: str) -> str:
    return f"{node} run={run_id}"


def parse_ready(data: str, run_id: str) -> str | None:
    """The node a READY announcement of this run names, or None (another run's, or a stray)."""
    suffix = ready_data("", run_id)
    return data[: -len(suffix)] if data.endswith(suffix) and len(data) > len(suffix) else None


def start_data(run_id: str) -> str:
    return f"start run={run_id}"


# The monitor's progress (PROGRESS, sensor_msgs/JointState): name = PROGRESS_FIELDS, position =
# their values. The world takes it as backpressure (and as the acknowledgement of failures), the
# supervisor as its progress line.
PROGRESS_FIELDS = ("step", "steps", "lambda2", "failures")


class Progress(NamedTuple):
    step: int  # the last step whose lambda2 the monitor recorded
    steps: int
    lambda2: float  # at that step (NaN before the first)
    failures: int  # robot failures the monitor has seen


def progress_msg(p: Progress, dt_ns: int) -> JointState:
    msg = JointState()
    t = max(p.step, 0) * dt_ns
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t, 1_000_000_000)
    msg.name = list(PROGRESS_FIELDS)
    msg.position = [float(max(p.step, 0)), float(p.steps), float(p.lambda2), float(p.failures)]
    return msg


def parse_progress(msg: JointState) -> Progress | None:
    """The progress a message carries, or None unless it is laid out as ``progress_msg`` writes
    it with a finite step count and failure count."""
    if list(msg.name) != list(PROGRESS_FIELDS) or len(msg.position) != len(PROGRESS_FIELDS):
        return None
    step, steps, l2, failures = msg.position
    if not all(math.isfinite(x) and x >= 0 and x == int(x) for x in (step, steps, failures)):
        return None
    return Progress(int(step), int(steps), float(l2), int(failures))


@dataclass(frozen=True)
class Topic:
    name: str
    type: type
    qos: object
    publisher: str
    stamped: bool  # carries a Header/Time as its first field (the bag's log time is read from it)

    @property
    def typename(self) -> str:
        mod = self.type.__module__.split(".")[0]
        return f"{mod}/msg/{self.type.__name__}"


def robot(i: int, name: str) -> str:
    return f"/robot_{i}/{name}"


def run_topics(n: int) -> list[Topic]:
    out = [
        Topic("/clock", Clock, qos.CONTROL, "world", True),
        Topic("/world/poses", PoseArray, qos.CONTROL, "world", True),
        Topic(health.ROBOT_STATUS, DiagnosticArray, qos.LATCHED, "world", True),
        Topic(health.DIAGNOSTICS, DiagnosticArray, qos.CONTROL, "every node", True),
    ]
    for i in range(n):
        out += [
            Topic(robot(i, "pose"), PoseStamped, qos.CONTROL, "world", True),
            Topic(robot(i, "obstacles"), PoseArray, qos.CONTROL, "world", True),
            Topic(robot(i, "packet"), JointState, qos.RADIO, f"robot_{i}", True),
            Topic(robot(i, "inbox"), JointState, qos.RADIO, "relay", True),
            Topic(robot(i, "path"), PoseArray, qos.CONTROL, f"robot_{i}", True),
            Topic(robot(i, "lambda2_estimate"), Float64, qos.CONTROL, f"robot_{i}", False),
            Topic(robot(i, "u_c"), Vector3Stamped, qos.CONTROL, f"robot_{i}", True),
            Topic(robot(i, "u_c_filtered"), Vector3Stamped, qos.CONTROL, f"robot_{i}", True),
        ]
    return out


MONITOR_TOPICS = [
    Topic("/monitor/lambda2", Float64, qos.CONTROL, "monitor", False),
    Topic(MARKERS, MarkerArray, qos.CONTROL, "monitor", True),
]
HANDSHAKE = [
    Topic(READY, String, qos.LATCHED, "every node", False),
    Topic(START, String, qos.LATCHED, "supervisor", False),
]
