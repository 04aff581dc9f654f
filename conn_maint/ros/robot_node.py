"""robot_<i>: one robot. Holds its nu, z, w and low-pass filter state and its receiver policy's
state per link; sees only what the world tells it it perceives (its pose and the obstacles it
senses) and the inbox the relay delivers.

At each radio tick k (every M = radio.period / dt steps), once perception(k) and inbox(k) are in:
its receiver policy (``core.receivers.receive``) turns what arrived into the nu values it uses,
then ``core.law.row_tick`` integrates its own state for M steps of dt with that inbox held (the
functions the batch kernel calls for every robot) -> publish telemetry(k) (its estimate, u^c,
filtered u^c, and its path: its pose at step k, then its position after each step, k+1 .. k+M)
-> publish its radio packet for tick k+M. Sending the packet in the same callback keeps the radio
off the world's critical path. ``roles.robot.RobotController`` is that computation; what
triggers it (every input of the tick in, or the node's own timer) is the node's business.

Topics are ``robot_<i>/...`` relative to the node's namespace (the team's), whatever the node is
called: ``robot_node --ros-args -r __ns:=/team1 -p robot_id:=2`` is robot 2 of team1 (its node
name robot_2 unless remapped).
"""

from __future__ import annotations

import functools
import re
import sys

import numpy as np
from rclpy.parameter import Parameter

from .. import warmup
from ..core import law
from ..recording import wire
from ..roles.robot import EMPTY_INBOX, RobotController
from . import graph_topics as gt
from . import messages, params
from .node_base import LockstepNode, help_requested, run_nodes


def _role(node) -> str:
    return f"robot_{params.declare_robot_id(node, node.cfg)}"


class RobotNode(LockstepNode):
    """Robot i's node: its messages in and out; when a tick runs is its trigger's business
    (``LockstepTicks``, or ``TimerTicks`` in ``ros.mode = async``)."""

    def __init__(self, name: str = "robot", **node_kwargs):
        super().__init__(name, role=_role, **node_kwargs)
        # compiled code loaded (or compiled) before ready, not mid-step
        warmup.warm_up_robot(self.cfg)
        cfg = self.cfg
        self.i = int(self.role.removeprefix("robot_"))
        if self.get_name() == "robot":
            self.get_logger().warn(
                f"named 'robot': give robot_id on the command line (-p robot_id:={self.i}) or "
                f"-r __node:=robot_{self.i}, so that two robots do not share a node name"
            )
        self.brain = RobotController(cfg, self.i)
        self.k = 0  # the tick this robot is on
        self.packet_pub = self.publisher(self.topic(gt.robot(self.i, "packet")))
        self.telemetry_pub = self.publisher(self.topic(gt.robot(self.i, "telemetry")))
        self.trigger = (TimerTicks if cfg.ros.mode == "async" else LockstepTicks)(self)
        self.subscribe(self.topic(gt.robot(self.i, "perception")), self._on_perception)
        self.subscribe(self.topic(gt.robot(self.i, "inbox")), self._on_inbox)

    def on_start(self) -> None:
        self.send_packet()
        self.trigger.on_start()

    def send_packet(self) -> None:
        nu, z, w = self.brain.packet()
        xy = self.brain.row.p[0]  # where it is at the tick it sends for
        t_ns = self.k * self.dt_ns
        self.packet_pub.publish(
            wire.encode_packet(t_ns, self.run_id, self.k, self.i, nu, z, w, xy)
        )

    def _on_perception(self, data: bytes) -> None:
        try:
            self.trigger.on_perception(
                *messages.parse_perception(data, self.cfg.robots, self.run_id, self.i, self.dt_ns)
            )
        except messages.BadMessage as exc:
            self.reject(exc)

    def _on_inbox(self, data: bytes) -> None:
        try:
            k, entries = messages.parse_inbox(
                data, self.cfg.robots, self.run_id, self.i, self.dt_ns
            )
            self.trigger.on_inbox(k, entries)
        except messages.BadMessage as exc:
            self.reject(exc)

    def run_tick(self, tick) -> None:
        """Tick ``self.k``: ``tick(substeps)`` (the controller: its output at the tick and its
        path), then telemetry (with the path) and diagnostics out, and the packet of the next
        tick."""
        k = self.k
        substeps = self.ticks.substeps(k)
        self.brain.draw_reading(k)
        out, path = tick(substeps)
        t_ns = k * self.dt_ns
        self.telemetry_pub.publish(
            wire.encode_telemetry(
                t_ns,
                self.run_id,
                self.i,
                out[law.LAM],
                out[[law.UC_X, law.UC_Y]],
                out[[law.UF_X, law.UF_Y]],
                path,
            )
        )
        self.k += max(substeps, 1)
        if self.k <= self.cfg.steps:
            self.send_packet()
        if self.diagnostics_due(k):  # after the tick's messages: off the world's critical path
            self.publish_diagnostics(k, **self.trigger.counters(), **self.brain.counts)

    def finish(self) -> None:
        exceeded = self.brain.counts["sensing_exceeded"]
        note = (
            f"; moved beyond its sensed obstacles (ros.sense_margin) in {exceeded} ticks"
            if exceeded
            else ""
        )
        extra = "".join(f"; {k} {v}" for k, v in self.trigger.counters().items())
        print(
            f"robot_{self.i}: stopped at step {min(self.k, self.cfg.steps)}; rejected "
            f"{self.rejected_so_far()}{extra}{note}",
            flush=True,
        )


class LockstepTicks:
    """Tick k runs once perception(k) and inbox(k) are both in (lockstep and realtime: the
    world paces the ticks). Nothing stands in for a missing message, however long it takes: the
    radio is read reliably here (``qos.radio_in``), so a message is late, never lost, while its
    sender lives; a dead sender is the supervisor's to report and the world's to declare."""

    def __init__(self, robot: RobotNode):
        self.robot = robot
        self.perceived: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self.inbox: dict[int, np.ndarray] = {}

    def on_start(self) -> None:
        pass

    def counters(self) -> dict[str, int]:
        return {}

    def _keep(self, k: int, store: dict, value) -> None:
        """A (well-formed) message must be of the tick the robot is on, and not yet seen."""
        messages.check_step(k, self.robot.k)
        if k in store:
            raise messages.BadMessage("duplicate", f"step {k}")
        store[k] = value
        self._try_tick()

    def on_perception(self, k: int, xy, obstacles) -> None:
        # The world moves a robot along the path it sent, so its pose is where the robot already
        # knows it is; and it sends the obstacles within the sensing horizon of that pose.
        brain = self.robot.brain
        if not np.array_equal(xy, brain.row.p[0]):
            raise messages.BadMessage("foreign_run", f"pose {xy} is not where this robot is")
        reach = brain.sense_horizon + 1e-9
        if len(obstacles) and np.max(np.hypot(*(obstacles - brain.row.p[0]).T)) > reach:
            raise messages.BadMessage("foreign_run", "obstacles beyond this robot's horizon")
        self._keep(k, self.perceived, (xy, obstacles))

    def on_inbox(self, k: int, entries) -> None:
        self._keep(k, self.inbox, entries)

    def _try_tick(self) -> None:
        robot, k = self.robot, self.robot.k
        if k > robot.cfg.steps or k not in self.perceived or k not in self.inbox:
            return
        (pose, sensed), entries = self.perceived.pop(k), self.inbox.pop(k)
        robot.run_tick(lambda substeps: robot.brain.step(pose, sensed, entries, substeps))


class TimerTicks:
    """``ros.mode = async``: a tick every radio period on the robot's own wall clock, with the
    latest pose, obstacles and inbox it has, whatever their age, waiting for nobody; without a
    newer pose it starts from where it dead-reckoned itself to. Each inbox goes through the
    receiver policy once, when it arrives. Counts the ages (in steps) of what each tick used."""

    def __init__(self, robot: RobotNode):
        self.robot = robot
        self.pose = None  # (step, xy) newer than the last tick's
        self.pose_k = -1
        self.sensed = np.zeros((0, 2))
        self.inbox = robot.brain.receive(EMPTY_INBOX)
        self.inbox_k = -1
        self.ages = dict(ticks=0, pose_age_sum=0, pose_age_max=0, inbox_age_sum=0, inbox_age_max=0)

    def on_start(self) -> None:
        # tick 0 now, from where the scenario starts this robot (the world's tick 0 too)
        self.robot.create_timer(self.robot.cfg.radio_tick, self._tick, clock=self.robot.steady)
        self._tick()

    def counters(self) -> dict[str, int]:
        return dict(self.ages)

    def _newer(self, k: int, last: int) -> None:
        if k <= last:
            raise messages.BadMessage("stale", f"step {k} <= {last}")

    def on_perception(self, k: int, xy, obstacles) -> None:
        self._newer(k, self.pose_k)
        self.pose, self.pose_k, self.sensed = xy, k, obstacles

    def on_inbox(self, k: int, entries) -> None:
        self._newer(k, self.inbox_k)
        self.inbox, self.inbox_k = self.robot.brain.receive(entries), k

    def _tick(self) -> None:
        robot = self.robot
        if robot.k > robot.cfg.steps:
            return
        a = self.ages
        a["ticks"] += 1
        for kind, since in (("pose", self.pose_k), ("inbox", self.inbox_k)):
            # (a clock a little ahead of this robot's gives no negative age)
            age = max(robot.k - since, 0) if since >= 0 else 0
            a[f"{kind}_age_sum"] += age
            a[f"{kind}_age_max"] = max(a[f"{kind}_age_max"], age)
        pose, self.pose = self.pose, None
        robot.run_tick(lambda substeps: robot.brain.tick(pose, self.sensed, self.inbox, substeps))


ROBOTS_FLAG = "--robots"  # before --ros-args: several robots in this process, e.g. --robots 0,1,2


def robots_in_process(argv: list[str]) -> list[int] | None:
    """The robot ids given with ``--robots i,j,...`` (ahead of ``--ros-args``), or None (one robot,
    its id the ``robot_id`` parameter)."""
    head = argv[: argv.index("--ros-args")] if "--ros-args" in argv else argv
    if ROBOTS_FLAG not in head:
        return None
    at = head.index(ROBOTS_FLAG)
    text = head[at + 1] if at + 1 < len(head) else ""
    if not re.fullmatch(r"\d+(,\d+)*", text):
        raise SystemExit(f"robot_node: {ROBOTS_FLAG} {text!r}: expected ids like 0,1,2")
    return [int(x) for x in text.split(",")]


def robot_id_argument(argv: list[str]) -> int | None:
    """The ``robot_id`` given as ``-p robot_id:=N`` (or ``--param``) among the ROS arguments: the
    node is named after it (robot_<N>), which a node's name must be before it can read its
    parameters."""
    ros = argv[argv.index("--ros-args") + 1 :] if "--ros-args" in argv else []
    for flag, value in zip(ros, ros[1:], strict=False):
        m = re.fullmatch(r"robot_id:=(\d+)", value)
        if flag in ("-p", "--param") and m:
            return int(m.group(1))
    return None


ROBOT_HELP = """  robot_id        this robot's index i (0 .. robots-1): its topics are
                  robot_<i>/... in the node's namespace; the node is named robot_<i>
  --robots i,j,.. (before --ros-args) several robots in this process, each its own node
"""


def main(args=None) -> int:
    argv = sys.argv if args is None else args
    if help_requested(args, __doc__, "robot_node", ROBOT_HELP):
        return 0
    ids = robots_in_process(argv)
    if ids is None:
        rid = robot_id_argument(argv)
        name = "robot" if rid is None else f"robot_{rid}"
        return run_nodes([functools.partial(RobotNode, name)], args)
    # one process, one executor, several robots: each its own node, robot_<i>
    return run_nodes(
        [
            functools.partial(
                RobotNode, f"robot_{i}", parameter_overrides=[Parameter("robot_id", value=i)]
            )
            for i in ids
        ],
        args,
        roles=[f"robot_{i}" for i in ids],
    )


if __name__ == "__main__":
    sys.exit(main())
