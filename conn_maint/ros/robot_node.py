"""robot_<i>: one robot. Holds its nu, z, w and low-pass filter state and its receiver policy's
state per link; sees only its own pose, the obstacles the world says it senses, and the inbox the
relay delivers.

At each radio tick k (every M = radio.period / dt steps), once pose(k), obstacles(k) and inbox(k)
are in: its receiver policy (``core.receivers.receive``) turns what arrived into the nu values it
uses, then ``core.law.row_tick`` integrates its own state for M steps of dt with that inbox held
(the functions the batch kernel calls for every robot) -> publish path(k) (geometry_msgs/PoseArray:
its pose at step k, then its position after each step, k+1 .. k+M) and telemetry(k) (its estimate,
u^c and filtered u^c) -> publish its radio packet for tick k+M. Sending the packet in the same
callback keeps the radio off the world's critical path. ``roles.robot.RobotController`` is that
computation; what triggers it (every input of the tick in, or the node's own timer) is the node's
business.
"""

from __future__ import annotations

import functools
import re
import sys

import numpy as np
from geometry_msgs.msg import PoseArray, PoseStamped
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from .. import warmup
from ..core import law
from ..recording import cdr
from ..roles.robot import EMPTY_INBOX, RobotController
from . import messages, params, qos
from .node_base import LockstepNode, run, run_nodes


class RobotNode(LockstepNode):
    """Robot i's node: its messages in and out; when a tick runs is its trigger's business
    (``LockstepTicks``, or ``TimerTicks`` in ``ros.mode = async``)."""

    def __init__(self, **node_kwargs):
        super().__init__("robot", **node_kwargs)
        # compiled code loaded (or compiled) before ready, not mid-step
        warmup.warm_up_robot(self.cfg)
        cfg = self.cfg
        self.i = params.declare_robot_id(self, cfg)
        self.brain = RobotController(cfg, self.i)
        self.k = 0  # the tick this robot is on
        # relative names: the supervisor starts each robot in namespace /robot_<i>
        self.packet_pub = self.expect(
            self.create_publisher(JointState, "packet", qos.RADIO_OUT), 2
        )
        self.path_pub = self.expect(self.create_publisher(PoseArray, "path", qos.CONTROL), 2)
        self.telemetry_pub = self.expect(
            self.create_publisher(JointState, "telemetry", qos.CONTROL), 1
        )
        self.trigger = (TimerTicks if cfg.ros.mode == "async" else LockstepTicks)(self)
        for sub in (
            self.create_subscription(PoseStamped, "pose", self._on_pose, qos.CONTROL, raw=True),
            self.create_subscription(
                PoseArray, "obstacles", self._on_obstacles, qos.CONTROL, raw=True
            ),
            self.create_subscription(
                JointState, "inbox", self._on_inbox, qos.radio_in(cfg.ros.mode)
            ),
        ):
            self.expect(sub, 1)  # each from one publisher (world, world, relay)
        if self.get_namespace() != f"/robot_{self.i}":
            raise params.ParameterError(
                f"robot_id = {self.i} runs in namespace {self.get_namespace()!r}; "
                f"expected /robot_{self.i}"
            )

    def on_start(self) -> None:
        self.send_packet()
        self.trigger.on_start()

    def send_packet(self) -> None:
        nu, z, w = self.brain.packet()
        xy = self.brain.row.p[0]  # where it is at the tick it sends for
        self.packet_pub.publish(
            messages.packet(self.i, self.k, self.dt_ns, nu, z, w, self.run_id, xy=xy)
        )

    def _on_pose(self, data: bytes) -> None:
        try:
            k, xy = messages.raw_stamped_xy(data, 7, self.dt_ns)
            self.trigger.on_pose(k, xy)
        except messages.BadMessage as exc:
            self.reject(exc)

    def _on_obstacles(self, data: bytes) -> None:
        try:
            k, pts = messages.raw_points(data, self.dt_ns)
            self.trigger.on_obstacles(k, pts)
        except messages.BadMessage as exc:
            self.reject(exc)

    def _on_inbox(self, msg: JointState) -> None:
        try:
            senders, rows = messages.parse_inbox(msg, self.cfg.robots, self.run_id)
            k = messages.step_of(msg.header.stamp, self.dt_ns)
            seq = rows[:, 0]
            if np.any(seq > k) or np.any(seq < 0) or np.any(seq != np.floor(seq)):
                raise messages.BadMessage("malformed", "inbox seq after its stamp, or not a step")
            if np.any(senders == self.i):
                raise messages.BadMessage("malformed", "inbox lists the receiver")
            self.trigger.on_inbox(k, senders, rows)
        except messages.BadMessage as exc:
            self.reject(exc)

    def run_tick(self, pose, sensed, inbox: law.Inbox) -> None:
        """Tick ``self.k``: the controller, then path, telemetry and diagnostics out, and the
        packet of the next tick."""
        k = self.k
        substeps = self.ticks.substeps(k)
        out, path = self.brain.tick(pose, sensed, inbox, substeps)
        t_ns = k * self.dt_ns
        if self.diagnostics_due(k):
            self.publish_diagnostics(k, **self.trigger.counters(), **self.brain.counts)
        self.path_pub.publish(cdr.encode_pose_array(t_ns, messages.FRAME, path))
        values = out[[law.LAM, law.UC_X, law.UC_Y, law.UF_X, law.UF_Y]]
        self.telemetry_pub.publish(messages.telemetry(self.i, k, self.dt_ns, values, self.run_id))
        self.k += max(substeps, 1)
        if self.k <= self.cfg.steps:
            self.send_packet()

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
    """Tick k runs once pose(k), obstacles(k) and inbox(k) are all in (lockstep and realtime: the
    world paces the ticks). Nothing stands in for a missing message, however long it takes: the
    radio is read reliably here (``qos.radio_in``), so a message is late, never lost, while its
    sender lives; a dead sender is the supervisor's to report and the world's to declare."""

    def __init__(self, robot: RobotNode):
        self.robot = robot
        self.pose: dict[int, np.ndarray] = {}
        self.sensed: dict[int, np.ndarray] = {}
        self.inbox: dict[int, tuple] = {}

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

    def on_pose(self, k: int, xy) -> None:
        # The world moves a robot along the path it sent, so its pose is where the robot already
        # knows it is: a pose of another run (no run id on geometry messages) is told apart.
        if not np.array_equal(xy, self.robot.brain.row.p[0]):
            raise messages.BadMessage("foreign_run", f"pose {xy} is not where this robot is")
        self._keep(k, self.pose, xy)

    def on_obstacles(self, k: int, pts) -> None:
        # the world sends the obstacles within the sensing horizon of this robot's pose
        reach = self.robot.brain.sense_horizon + 1e-9
        if len(pts) and np.max(np.hypot(*(pts - self.robot.brain.row.p[0]).T)) > reach:
            raise messages.BadMessage("foreign_run", "obstacles beyond this robot's horizon")
        self._keep(k, self.sensed, pts)

    def on_inbox(self, k: int, senders, rows) -> None:
        self._keep(k, self.inbox, (senders, rows))

    def _try_tick(self) -> None:
        robot, k = self.robot, self.robot.k
        if (
            k > robot.cfg.steps
            or k not in self.pose
            or k not in self.sensed
            or k not in self.inbox
        ):
            return
        inbox = robot.brain.receive(*self.inbox.pop(k))
        robot.run_tick(self.pose.pop(k), self.sensed.pop(k), inbox)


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
        self.inbox = robot.brain.receive(*EMPTY_INBOX)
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

    def on_pose(self, k: int, xy) -> None:
        self._newer(k, self.pose_k)
        self.pose, self.pose_k = xy, k

    def on_obstacles(self, k: int, pts) -> None:
        self.sensed = pts

    def on_inbox(self, k: int, senders, rows) -> None:
        self._newer(k, self.inbox_k)
        self.inbox, self.inbox_k = self.robot.brain.receive(senders, rows), k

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
        robot.run_tick(pose, self.sensed, self.inbox)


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


def main(args=None) -> int:
    ids = robots_in_process(sys.argv if args is None else args)
    if ids is None:
        return run(RobotNode, args)
    # one process, one executor, several robots: each its own node in its own namespace
    return run_nodes(
        [
            functools.partial(
                RobotNode,
                namespace=f"/robot_{i}",
                parameter_overrides=[Parameter("robot_id", value=i)],
            )
            for i in ids
        ],
        args,
    )


if __name__ == "__main__":
    sys.exit(main())
