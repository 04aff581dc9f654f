"""Every topic of a mission: its name, type, QoS, publisher and readers; the handshake's texts.

Names are relative, so a whole team lives under one namespace (``conn-maint run --namespace
team1``, or ``-r __ns:=/team1`` on a node started by hand) and several teams share a domain. Only
what is global by convention is absolute: ``/clock`` and ``/diagnostics``.

Who reads what decides the DDS endpoints a process needs (``ros.bus``): a reader in the process
of a topic's only publisher is served in that process, the others by one DDS reader per process
and QoS; and how many matches each endpoint must have before the mission starts
(``expected_matches``).
"""

from __future__ import annotations

import hashlib
import re
from dataclasses import dataclass
from functools import cache
from typing import NamedTuple

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseArray
from nav_msgs.msg import Path
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64, String
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import MarkerArray

from conn_maint_interfaces.msg import Inbox, Packet, Perception, Progress, Telemetry

from ..recording import health, topics
from . import qos

# the names the recording also needs live in recording.topics (no rclpy there)
CLOCK, POSES, LAMBDA2 = topics.CLOCK, topics.POSES, topics.LAMBDA2
ROBOT_STATUS, DIAGNOSTICS = health.ROBOT_STATUS, health.DIAGNOSTICS
PROGRESS = "monitor/progress"
MARKERS = topics.MARKERS
TF = "tf"  # relative, as namespaced robots' tf is: /team1/tf (remap to /tf for one team)
READY = "conn_maint/ready"
START = "conn_maint/start"
END = "conn_maint/end"
GONE = "conn_maint/gone"

EVERY_NODE = "every node"
CORE = ("world", "relay", "monitor")


def robot(i: int, name: str) -> str:
    return topics.robot_topic(i, name)


@dataclass(frozen=True)
class Topic:
    name: str  # relative to the team's namespace, or absolute (/clock, /diagnostics)
    type: type
    qos: object  # as offered
    publisher: str  # a role (world, relay, monitor, robot_<i>) or EVERY_NODE
    readers: tuple[str, ...]  # the mission's roles that read it (the supervisor's reads aside)
    per_tick: bool = False  # one message per radio tick, which the record must hold whole
    recorded: bool = True  # the monitor records it

    @property
    def typename(self) -> str:
        mod = self.type.__module__.split(".")[0]
        return f"{mod}/msg/{self.type.__name__}"


def run_topics(n: int) -> list[Topic]:
    """What the nodes exchange and the monitor records (the supervisor reads some too)."""
    out = [
        Topic(CLOCK, Clock, qos.CONTROL, "world", ()),  # for tools; the monitor writes its own
        Topic(POSES, PoseArray, qos.CONTROL, "world", ("relay", "monitor"), per_tick=True),
        Topic(ROBOT_STATUS, DiagnosticArray, qos.LATCHED, "world", ("relay", "monitor")),
        Topic(DIAGNOSTICS, DiagnosticArray, qos.CONTROL, EVERY_NODE, ("monitor",)),
        Topic(PROGRESS, Progress, qos.CONTROL, "monitor", ("world",), recorded=False),
    ]
    for i in range(n):
        me = f"robot_{i}"
        out += [
            Topic(robot(i, "perception"), Perception, qos.CONTROL, "world", (me, "monitor"), True),
            Topic(robot(i, "inbox"), Inbox, qos.RADIO_OUT, "relay", (me, "monitor"), True),
            Topic(robot(i, "packet"), Packet, qos.RADIO_OUT, me, ("relay", "monitor"), True),
            Topic(robot(i, "telemetry"), Telemetry, qos.CONTROL, me, ("world", "monitor"), True),
        ]
    return out


def monitor_topics(n: int) -> list[Topic]:
    """What the monitor publishes for people and tools (and records)."""
    return [
        Topic(LAMBDA2, Float64, qos.CONTROL, "monitor", ()),
        Topic(MARKERS, MarkerArray, qos.CONTROL, "monitor", ()),
        Topic(TF, TFMessage, qos.CONTROL, "monitor", ()),
        *[Topic(robot(i, "trail"), Path, qos.CONTROL, "monitor", ()) for i in range(n)],
    ]


RADIO = ("inbox", "packet")  # read best effort by relay and robots in ros.mode = async


@cache
def by_name(n: int) -> dict[str, Topic]:
    return {t.name: t for t in run_topics(n) + monitor_topics(n)}


def reader_qos(topic: Topic, role: str, mode: str):
    """The QoS ``role`` reads ``topic`` with: the radio as qos.radio_in for relay and robots (the
    monitor records every radio message, so it reads reliably), everything else as offered."""
    kind = topic.name.rsplit("/", 1)[-1]
    if kind in RADIO and role != "monitor":
        return qos.radio_in(mode)
    return topic.qos


class Deployment(NamedTuple):
    """Which roles share a process: the core (world, relay, monitor) as one composed process, or
    a process each; robots never read each other's topics, so how they share processes does not
    change who talks to whom."""

    compose_core: bool

    def process(self, role: str) -> str:
        return "core" if self.compose_core and role in CORE else role

    def served_here(self, topic: Topic, role: str) -> bool:
        """``role`` gets ``topic`` in its own process (its only publisher lives there)."""
        return topic.publisher != EVERY_NODE and self.process(topic.publisher) == self.process(
            role
        )

    def dds_readers(self, topic: Topic, mode: str) -> set[tuple[str, str]]:
        """The DDS readers of ``topic``: one per process and QoS among its readers that are not
        served in their publisher's process."""
        return {
            (self.process(r), repr(reader_qos(topic, r, mode)))
            for r in topic.readers
            if not self.served_here(topic, r)
        }


def expected_matches(topic: Topic, deployment: Deployment, mode: str) -> int:
    """How many DDS readers a publisher of ``topic`` must have matched before the mission starts
    (a sample written before a reader matched never reaches it)."""
    return len(deployment.dds_readers(topic, mode))


# The handshake: each node announces "<fully qualified name> run=<run id> config=<digest>
# at=<host>:<pid>" on READY (latched) once its endpoints have matched; the supervisor that owns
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


HANDSHAKE = [
    Topic(READY, String, qos.LATCHED, EVERY_NODE, (), recorded=False),
    Topic(START, String, qos.LATCHED, "supervisor", (), recorded=False),
    Topic(END, String, qos.LATCHED, "supervisor", (), recorded=False),
    Topic(GONE, String, qos.LATCHED, "supervisor", (), recorded=False),
]
