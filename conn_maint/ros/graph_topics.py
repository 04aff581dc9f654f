"""Every topic of a run: name, type, QoS and publisher. The monitor records exactly these."""

from __future__ import annotations

from dataclasses import dataclass

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseArray, PoseStamped, TwistStamped, Vector3Stamped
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


def ready_data(node: str, run_id: str) -> str:
    return f"{node} run={run_id}"


def start_data(run_id: str) -> str:
    return f"start run={run_id}"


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
            Topic(robot(i, "cmd_vel"), TwistStamped, qos.CONTROL, f"robot_{i}", True),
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
