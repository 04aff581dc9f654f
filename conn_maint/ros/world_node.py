"""world: owns simulated time and the robots' true positions.

Lockstep, per radio tick k (every M = radio.period / dt steps): publishes tick k (``/clock``,
``world/poses``, and to each live robot its ``perception``: its pose and the obstacles it senses),
then waits for every live robot's ``telemetry`` stamped k, whose path is its pose at k and the M
positions it moves through to the next tick, integrated by the robot with the law and forward
Euler as the batch simulator integrates them. The world moves each robot along it (the robot's
pose at tick k+M is the path's last point) and publishes tick k+M. After the last step it
publishes the final poses and waits to be shut down.

Obstacles: a robot is sent those within its sensing radius of its pose at the tick, plus
``ros.sense_margin`` when M > 1 (it moves between ticks, and its law counts only those in range at
each step; a robot that moves farther than the margin within a tick counts it).

``ros.mode = realtime``: the same lockstep, but tick k is released no earlier than k dt after the
start on the wall clock (sim time = wall time). A tick released more than ``ros.late_tolerance``
after that deadline is late; late ticks and the worst lateness are counted (``/diagnostics``).

Robot failure: a robot whose process ended (a supervisor reports it on ``/conn_maint/gone`` as
soon as it sees the process gone) is declared failed at the tick the world is on, k. It stands
still from step k on (a path it sent for k is not applied), gets no more perception, and
leaves the radio graph from the next tick, k+M (``world/robot_status``, latched). Tick k+M is
published only once the monitor has acknowledged the failure, so the relay and the monitor apply
it from the same step. A live process is waited for, however slow: only as the last resort
against a hang is a robot whose path(k) is ``ros.robot_timeout`` late while others answered
declared failed too. A tick that no robot answers, or that waits on a recorder that stopped
catching up, for ``ros.step_timeout`` aborts the run.
"""

from __future__ import annotations

import sys

import numpy as np
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String

from .. import warmup
from ..core import law, scenario
from ..recording import cdr, health, wire
from ..roles.robot import sense_horizon
from . import diagnostics, messages, qos
from . import graph_topics as gt
from .node_base import ALONE_HELP, LockstepNode, help_requested, run


class Pacer:
    """Wall-clock deadlines of the ticks (``ros.mode = realtime``): tick k is due k dt after the
    start. Counts the ticks released later than ``tolerance`` after their deadline."""

    def __init__(self, start_ns: int, dt_ns: int, tolerance_s: float):
        self.start_ns, self.dt_ns, self.tolerance_ns = start_ns, dt_ns, tolerance_s * 1e9
        self.released = self.late = 0
        self.worst_ns = 0

    def due_ns(self, k: int) -> int:
        return self.start_ns + k * self.dt_ns

    def ready(self, k: int, now_ns: int) -> bool:
        return now_ns >= self.due_ns(k)

    def record(self, k: int, now_ns: int) -> None:
        lateness = now_ns - self.due_ns(k)
        self.released += 1
        self.worst_ns = max(self.worst_ns, lateness)
        self.late += lateness > self.tolerance_ns

    def counters(self) -> dict[str, int]:
        return dict(
            ticks_released=self.released,
            late_ticks=self.late,
            worst_lateness_us=int(self.worst_ns // 1000),
        )


class WorldNode(LockstepNode):
    """The world's node: the true positions, what each robot is told at a tick, failures; when a
    tick is released is its trigger's business (``LockstepRelease``, paced in realtime, or
    ``TimerRelease`` in ``ros.mode = async``)."""

    def __init__(self, **node_kwargs):
        super().__init__("world", role="world", **node_kwargs)
        # compiled code loaded (or compiled) before ready, not mid-step
        warmup.warm_up_world(self.cfg)
        cfg = self.cfg
        sc = scenario.generate(cfg)
        self.p = sc.positions.copy()
        self.obstacles = np.ascontiguousarray(sc.obstacles, dtype=float).reshape(-1, 2)
        self._cand = np.zeros((1, max(len(self.obstacles), 1)), np.int64)
        self.sense_radius = sense_horizon(cfg)
        self.n = cfg.robots
        self.k = 0
        self.alive = np.ones(self.n, dtype=bool)
        self.failed: dict[int, health.Failure] = {}
        # for ros2 tools with use_sim_time; no node of ours reads it (the monitor writes its own)
        self.clock_pub = self.publisher(self.topic(gt.CLOCK))
        self.poses_pub = self.publisher(self.topic(gt.POSES))
        self.status_pub = self.publisher(self.topic(gt.ROBOT_STATUS))
        self.perception_pubs = [
            self.publisher(self.topic(gt.robot(i, "perception"))) for i in range(self.n)
        ]
        for i in range(self.n):
            self.subscribe(self.topic(gt.robot(i, "telemetry")), self._telemetry_callback(i))
        self.subscribe(self.topic(gt.PROGRESS), self._on_monitor_progress)
        self.create_subscription(String, gt.GONE, self._on_gone, qos.LATCHED)
        self.pacer: Pacer | None = None
        self.trigger = (TimerRelease if cfg.ros.mode == "async" else LockstepRelease)(self)
        self._t_first = None
        self._last_progress = None
        self.create_timer(0.5, self._watchdog, clock=self.steady)

    def on_start(self) -> None:
        self._t_first = self.steady.now()
        self.publish_status()
        self.trigger.on_start()

    def paced_timer(self, callback) -> None:
        """A timer every radio period, and the pacer whose deadlines are its calls: tick k is due
        k dt after the timer's start. (Deadlines read off a clock taken before the timer was made
        fell between its calls whenever this process was descheduled in between: every tick then
        waited for the call after its deadline, late by up to a period.)"""
        timer = self.create_timer(self.cfg.radio_tick, callback, clock=self.steady)
        now = self.steady.now().nanoseconds
        start = now + timer.time_until_next_call() - timer.timer_period_ns
        self.pacer = Pacer(start, self.dt_ns, self.cfg.ros.late_tolerance)

    def publish_status(self) -> None:
        status = diagnostics.robot_status(self.k, self.dt_ns, self.n, self.failed, self.run_id)
        self.status_pub.publish(serialize_message(status))

    def publish_tick(self) -> None:
        """Tick ``self.k`` out: /clock, world/poses, each live robot's perception."""
        k, t_ns = self.k, self.k * self.dt_ns
        if self.pacer is not None:
            self.pacer.record(k, self.steady.now().nanoseconds)
        self.clock_pub.publish(serialize_message(Clock(clock=messages.step_time(k, self.dt_ns))))
        self.poses_pub.publish(cdr.encode_pose_array(t_ns, messages.FRAME, self.p))
        for i in np.nonzero(self.alive)[0]:
            count = law.sense_obstacles(
                *self.p[i], self.obstacles, self.sense_radius, self._cand, 0
            )
            sensed = self.obstacles[self._cand[0, :count]]
            self.perception_pubs[i].publish(
                wire.encode_perception(t_ns, self.run_id, int(i), self.p[i], sensed)
            )
        if self.diagnostics_due(k):  # after the tick: off the robots' critical path
            self.publish_diagnostics(k, **self._counters())
        self._last_progress = self.steady.now()

    def _counters(self) -> dict[str, int]:
        """robots_alive; wall_ms, the wall-clock time since the start (the supervisor's stepping
        rate is step / wall_ms); and the pacing counters in realtime and async."""
        wall_ns = (self.steady.now() - self._t_first).nanoseconds
        out = dict(robots_alive=int(self.alive.sum()), wall_ms=wall_ns // 1_000_000)
        if self.pacer is not None:
            out.update(self.pacer.counters())
        return out

    def _telemetry_callback(self, i: int):
        def on_telemetry(data: bytes) -> None:
            try:
                k, m = messages.parse_telemetry(data, self.n, self.run_id, i, self.dt_ns)
                if not self.alive[i]:
                    raise messages.BadMessage("from_failed_robot", f"robot_{i}")
                self.trigger.on_path(i, k, m.path[:, :2])
            except messages.BadMessage as exc:
                self.reject(exc)

        return on_telemetry

    def _on_monitor_progress(self, data: bytes) -> None:
        progress = messages.parse_progress(data, self.run_id)
        if progress is None:
            self.reject(messages.BadMessage("malformed", "monitor progress"))
            return
        # the monitor can be behind the world, never ahead; nor can it know more failures than were
        # declared
        if progress.step > self.k or progress.failures > len(self.failed):
            self.reject(messages.BadMessage("future", "monitor progress"))
            return
        self.trigger.on_progress(progress)

    def _on_gone(self, msg: String) -> None:
        """A supervisor saw robot processes end: their robots fail now, not after a timeout."""
        gone = gt.parse_gone(msg.data, self.run_id)
        if gone is None:
            self.reject(messages.BadMessage("foreign_run", "gone announcement"))
            return
        robots, why = gone
        if any(i >= self.n for i in robots):
            self.reject(messages.BadMessage("unknown_robot", "gone announcement"))
            return
        fresh = [i for i in robots if self.alive[i]]
        if fresh and self.k < self.cfg.steps:
            # (anyone in the domain can announce it: README, "what a domain id does not protect")
            self.declare_failed(fresh, f"{why} (announced on {gt.GONE}; only SROS 2 can tell who)")
            self.trigger.on_failure()

    def _watchdog(self) -> None:
        if self._last_progress is None or self.k >= self.cfg.steps:
            return
        waited = (self.steady.now() - self._last_progress).nanoseconds * 1e-9
        self.trigger.on_watchdog(waited)

    def declare_failed(self, robots: list[int], why: str) -> None:
        """``robots`` stop where they are and leave the graph from the next tick."""
        k = self.k
        for i in robots:
            self.alive[i] = False
            self.failed[i] = health.Failure(i, k + self.ticks.period, why)
            self.get_logger().error(
                f"robot_{i} declared failed at step {k} (t = {k * self.cfg.dt:.3f} s): {why}; it "
                "stands still and leaves the graph"
            )
        if self.alive.sum() < 2:
            self.fail(
                f"step {k}: only {int(self.alive.sum())} robot(s) left; a team needs 2; aborting "
                "the run"
            )
        self.publish_status()

    def finish(self) -> None:
        rate = ""
        if self._t_first is not None and self.k:
            wall = (self._last_progress - self._t_first).nanoseconds * 1e-9
            rate = f"; {self.k / max(wall, 1e-9):.0f} steps/s"
        if self.pacer is not None:
            c = self.pacer.counters()
            rate += (
                f"; {c['late_ticks']} of {c['ticks_released']} ticks late, worst "
                f"{c['worst_lateness_us'] / 1000:.2f} ms"
            )
        print(
            f"world ({self.cfg.ros.mode}): stopped at step {self.k} of {self.cfg.steps}; failed "
            f"robots {sorted(self.failed)}; rejected {self.rejected_so_far()}{rate}",
            flush=True,
        )


class LockstepRelease:
    """Tick k+M is released once every live robot's path(k) is in (and, in realtime, not before
    its wall-clock deadline); the world holds while the recorder is far behind or has not yet
    acknowledged a failure."""

    def __init__(self, world: WorldNode):
        self.world = world
        self.paths: dict[int, dict[int, np.ndarray]] = {}
        self.monitor_k = 0
        self.monitor_failures = 0  # failures the monitor has acknowledged
        self.held_back = False
        self.awaiting_deadline = False

    def on_start(self) -> None:
        if self.world.cfg.ros.mode == "realtime":
            self.world.paced_timer(self._on_deadline)
        self._release()

    def _release(self) -> None:
        world = self.world
        pacer = world.pacer
        if pacer is not None and not pacer.ready(world.k, world.steady.now().nanoseconds):
            self.awaiting_deadline = True
            return
        self.awaiting_deadline = False
        world.publish_tick()

    def _on_deadline(self) -> None:
        if self.awaiting_deadline:
            self._release()

    def on_path(self, i: int, k: int, path: np.ndarray) -> None:
        world = self.world
        if k == world.k == world.cfg.steps:
            return  # the last step's path is the pose alone, and never applied
        messages.check_step(k, world.k)
        if len(path) != world.ticks.period + 1 or np.any(path[0] != world.p[i]):
            raise messages.BadMessage(
                "malformed",
                f"path of {len(path)} poses from {path[:1]}, expected "
                f"{world.ticks.period + 1} from robot_{i}'s pose {world.p[i]}",
            )
        got = self.paths.setdefault(k, {})
        if i in got:
            raise messages.BadMessage("duplicate", f"path of robot_{i} for step {k}")
        got[i] = path
        self._maybe_advance()

    def _maybe_advance(self) -> None:
        world = self.world
        got = self.paths.get(world.k, {})
        if any(world.alive[i] and i not in got for i in range(world.n)):
            return
        self.paths.pop(world.k, None)
        for i, path in got.items():  # a robot declared failed at this tick stands still
            if world.alive[i]:
                world.p[i] = path[-1]
        world.k += world.ticks.period
        self._publish_or_hold()

    def _publish_or_hold(self) -> None:
        # Hold while the recorder is far behind (no silent drops), or has not yet seen a failure.
        world = self.world
        self.held_back = world.k - self.monitor_k > qos.BACKLOG or self.monitor_failures < len(
            world.failed
        )
        if not self.held_back:
            self._release()

    def on_failure(self) -> None:
        self._maybe_advance()

    def on_progress(self, progress: wire.Progress) -> None:
        self.monitor_k = max(self.monitor_k, progress.step)
        self.monitor_failures = max(self.monitor_failures, progress.failures)
        if self.held_back:
            self._publish_or_hold()

    def on_watchdog(self, waited: float) -> None:
        world = self.world
        if self.awaiting_deadline:
            return
        ros = world.cfg.ros
        got = self.paths.get(world.k, {})
        missing = [i for i in range(world.n) if world.alive[i] and i not in got]
        if self.held_back:
            if waited > ros.step_timeout:
                world.fail(
                    f"step {world.k}: the monitor is {world.k - self.monitor_k} steps behind and "
                    f"has not caught up for {waited:.1f} s; aborting the run"
                )
        elif got and missing and waited > ros.robot_timeout:
            world.declare_failed(
                missing,
                f"no path for step {world.k} within ros.robot_timeout = {ros.robot_timeout} s "
                "(hang guard: its process lives)",
            )
            self._maybe_advance()
        elif waited > ros.step_timeout:
            world.fail(
                f"step {world.k}: no path from robot(s) {missing} for {waited:.1f} s "
                f"(ros.step_timeout = {ros.step_timeout} s); aborting the run"
            )


class TimerRelease:
    """``ros.mode = async``: a tick every radio period on the world's own wall clock. Each robot
    moves with the velocity of its newest path (its mean over the path: where it ends minus
    where it starts, over M dt), held until a newer one arrives, as a robot base executes its last
    command; nobody is waited for. A robot whose paths stop for ros.robot_timeout is declared
    failed."""

    def __init__(self, world: WorldNode):
        self.world = world
        self.velocity = np.zeros((world.n, 2))
        self.newest = np.full(world.n, -1)
        self.heard = [None] * world.n  # wall clock of each robot's newest path

    def on_start(self) -> None:
        self.world.paced_timer(self._tick)
        self.world.publish_tick()

    def on_path(self, i: int, k: int, path: np.ndarray) -> None:
        world = self.world
        if k <= self.newest[i]:
            raise messages.BadMessage("stale", f"path of robot_{i} for step {k}")
        if len(path) != world.ticks.substeps(k) + 1:
            raise messages.BadMessage("malformed", f"path of {len(path)} poses")
        self.newest[i] = k
        self.heard[i] = world.steady.now()
        if len(path) > 1:
            self.velocity[i] = (path[-1] - path[0]) / world.cfg.radio_tick

    def _tick(self) -> None:
        world = self.world
        if world.k >= world.cfg.steps:
            return
        v = self.velocity * world.alive[:, None]  # a failed robot stands still
        for _ in range(world.ticks.period):
            world.p = world.p + world.cfg.dt * v
        world.k += world.ticks.period
        world.publish_tick()

    def on_failure(self) -> None:
        pass  # nobody is waited for

    def on_progress(self, progress: wire.Progress) -> None:
        pass  # nobody is waited for

    def on_watchdog(self, waited: float) -> None:
        world, ros = self.world, self.world.cfg.ros
        now = world.steady.now()
        silent = [
            i
            for i in range(world.n)
            if world.alive[i]
            and (now - (self.heard[i] or world._t_first)).nanoseconds * 1e-9 > ros.robot_timeout
        ]
        if len(silent) == int(world.alive.sum()):
            newest = max((t for t in self.heard if t is not None), default=world._t_first)
            quiet = (now - newest).nanoseconds * 1e-9
            if quiet > ros.step_timeout:
                world.fail(f"step {world.k}: no robot has sent a path for {quiet:.1f} s")
        elif silent:
            world.declare_failed(
                silent, f"no path for ros.robot_timeout = {ros.robot_timeout} s (async)"
            )


def main(args=None) -> int:
    if help_requested(args, __doc__, "world_node", ALONE_HELP):
        return 0
    return run(WorldNode, args)


if __name__ == "__main__":
    sys.exit(main())
