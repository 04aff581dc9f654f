"""Every topic of a run: name, type, QoS and publisher. The monitor records exactly these."""

from __future__ import annotations

import hashlib
import math
import re
from dataclasses import dataclass
from typing import NamedTuple

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseArray, PoseStamped
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, String
from visualization_msgs.msg import MarkerArray

from ..recording import health, topics
from . import qos

# the names the recording also needs live in recording.topics (no rclpy there)
CLOCK, POSES, LAMBDA2 = topics.CLOCK, topics.POSES, topics.LAMBDA2
READY = "/conn_maint/ready"
START = "/conn_maint/start"
END = "/conn_maint/end"
GONE = "/conn_maint/gone"
PROGRESS = "/monitor/progress"
MARKERS = "/viz/markers"


# The handshake: each node announces "<fully qualified name> run=<run id> config=<digest>
# at=<host>:<pid>" on READY (latched) once its publishers have matched; the supervisor that owns
# the core of the mission then sends "start run=<run id>" on START, and "end run=<run id>
# code=<exit>" on END (latched) when the monitor has finished, so the supervisors of other parts
# stop their nodes. ``at`` tells apart two processes that claim one node (two core parts of a run).


def config_digest(cfg) -> str:
    """A short hash of the resolved configuration: every node of a run must show the same."""
    return hashlib.sha256(cfg.to_json().encode()).hexdigest()[:12]


def ready_data(node: str, run_id: str, digest: str, at: str) -> str:
    return f"{node} run={run_id} config={digest} at={at}"


class Ready(NamedTuple):
    node: str
    digest: str
    at: str  # host:pid of the process that announced it


def parse_ready(data: str, run_id: str) -> Ready | None:
    """A READY announcement of this run, or None (another run's, or a stray)."""
    m = re.fullmatch(r"(\S+) run=(\S*) config=(\w+) at=(\S+)", data)
    return Ready(m.group(1), m.group(3), m.group(4)) if m and m.group(2) == run_id else None


def start_data(run_id: str) -> str:
    return f"start run={run_id}"


def end_data(run_id: str, code: int) -> str:
    return f"end run={run_id} code={code}"


def parse_end(data: str, run_id: str) -> int | None:
    """The exit code an END announcement of this run carries, or None."""
    m = re.fullmatch(r"end run=(\S*) code=(-?\d+)", data)
    return int(m.group(2)) if m and m.group(1) == run_id else None


# Process supervision: a supervisor whose robot process ended mid-mission announces on GONE
# (latched) "gone run=<run id> robots=<i,j,...> why=<text>"; the world declares those robots failed
# at once (a process that is merely slow or stopped is waited for).


def gone_data(run_id: str, robots: list[int], why: str) -> str:
    return f"gone run={run_id} robots={','.join(map(str, robots))} why={why}"


def parse_gone(data: str, run_id: str) -> tuple[list[int], str] | None:
    """(robots, why) of a GONE announcement of this run, or None."""
    m = re.fullmatch(r"gone run=(\S*) robots=(\d+(?:,\d+)*) why=(.*)", data)
    if not m or m.group(1) != run_id:
        return None
    return [int(x) for x in m.group(2).split(",")], m.group(3)


# The monitor's progress (PROGRESS, sensor_msgs/JointState): frame_id = monitor/<run id>, name =
# PROGRESS_FIELDS, position = their values. The world takes it as backpressure (and as the
# acknowledgement of failures), the supervisor as its progress line.
PROGRESS_FIELDS = ("step", "steps", "lambda2", "failures")


class Progress(NamedTuple):
    step: int  # the last step whose lambda2 the monitor recorded
    steps: int
    lambda2: float  # at that step (NaN before the first)
    failures: int  # robot failures the monitor has seen


def progress_msg(p: Progress, dt_ns: int, run_id: str) -> JointState:
    msg = JointState()
    msg.header.frame_id = f"monitor/{run_id}"
    t = max(p.step, 0) * dt_ns
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t, 1_000_000_000)
    msg.name = list(PROGRESS_FIELDS)
    msg.position = [float(max(p.step, 0)), float(p.steps), float(p.lambda2), float(p.failures)]
    return msg


def parse_progress(msg: JointState, run_id: str) -> Progress | None:
    """The progress a message of this run carries, or None unless it is laid out as
    ``progress_msg`` writes it with a finite step count and failure count."""
    if msg.header.frame_id != f"monitor/{run_id}":
        return None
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
        Topic(CLOCK, Clock, qos.CONTROL, "world", True),
        Topic(POSES, PoseArray, qos.CONTROL, "world", True),
        Topic(health.ROBOT_STATUS, DiagnosticArray, qos.LATCHED, "world", True),
        Topic(health.DIAGNOSTICS, DiagnosticArray, qos.CONTROL, "every node", True),
    ]
    for i in range(n):
        out += [
            Topic(robot(i, "pose"), PoseStamped, qos.CONTROL, "world", True),
            Topic(robot(i, "obstacles"), PoseArray, qos.CONTROL, "world", True),
            # as offered (reliable): the monitor, relay and robots read them reliably, but for
            # relay and robots in ros.mode = async (qos.radio_in)
            Topic(robot(i, "packet"), JointState, qos.RADIO_OUT, f"robot_{i}", True),
            Topic(robot(i, "inbox"), JointState, qos.RADIO_OUT, "relay", True),
            Topic(robot(i, "path"), PoseArray, qos.CONTROL, f"robot_{i}", True),
            Topic(robot(i, "telemetry"), JointState, qos.CONTROL, f"robot_{i}", True),
        ]
    return out


MONITOR_TOPICS = [
    Topic(LAMBDA2, Float64, qos.CONTROL, "monitor", False),
    Topic(MARKERS, MarkerArray, qos.CONTROL, "monitor", True),
]
HANDSHAKE = [
    Topic(READY, String, qos.LATCHED, "every node", False),
    Topic(START, String, qos.LATCHED, "supervisor", False),
    Topic(END, String, qos.LATCHED, "supervisor", False),
    Topic(GONE, String, qos.LATCHED, "supervisor", False),
]
