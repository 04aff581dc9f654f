"""world: owns simulated time and the robots' true positions; integrates p_dot = u.

Lockstep: publishes step k (``/clock``, ``/world/poses``, each live robot's ``pose`` and sensed
``obstacles``), then waits for every live robot's ``cmd_vel`` stamped k, integrates with forward
Euler (as the batch simulator does) and publishes step k+1. After the last step it publishes the
final poses and waits to be shut down.

Robot failure: a robot whose cmd_vel(k) is ``ros.robot_timeout`` late while others answered is
declared failed. It stands still from step k on (velocity 0), gets no more pose or obstacles, and
leaves the radio graph from step k+1 (``/world/robot_status``, latched). Step k+1 is published only
once the monitor has acknowledged the failure, so the relay and the monitor apply it from the same
step. A step that no robot answers, or that waits on a recorder that stopped catching up, for
``ros.step_timeout`` aborts the run.
"""

from __future__ import annotations

import sys

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseArray, PoseStamped, TwistStamped
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from .. import warmup
from ..core import law, scenario
from ..recording import health
from . import diagnostics, messages, qos
from . import graph_topics as gt
from .node_base import LockstepNode, run

# [m] a robot is sent the obstacles this much beyond its sensing radius: a superset of what its law
# counts whatever the rounding of the distance test (the law adds exact zeros for the others)
SENSE_MARGIN = 1e-6


class WorldNode(LockstepNode):
    def __init__(self):
        super().__init__("world")
        warmup.warm_up_world(
            self.cfg
        )  # compiled code loaded (or compiled) before ready, not mid-step
        cfg = self.cfg
        sc = scenario.generate(cfg)
        self.p = sc.positions.copy()
        self.obstacles = np.ascontiguousarray(sc.obstacles, dtype=float).reshape(-1, 2)
        self._cand = np.zeros((1, max(len(self.obstacles), 1)), np.int64)
        self.n = cfg.robots
        self.k = 0
        self.cmds: dict[int, dict[int, np.ndarray]] = {}
        self.alive = np.ones(self.n, dtype=bool)
        self._sensed_cache: dict[int, tuple[np.ndarray, PoseArray]] = {}
        self.failed: dict[int, health.Failure] = {}
        self.clock_pub = self.expect(self.create_publisher(Clock, "/clock", qos.CONTROL), 1)
        self.poses_pub = self.expect(
            self.create_publisher(PoseArray, "/world/poses", qos.CONTROL), 2
        )
        self.status_pub = self.expect(
            self.create_publisher(DiagnosticArray, health.ROBOT_STATUS, qos.LATCHED), 2
        )
        self.pose_pubs, self.obst_pubs = [], []
        for i in range(self.n):
            # each robot and the monitor subscribe
            self.pose_pubs.append(
                self.expect(
                    self.create_publisher(PoseStamped, gt.robot(i, "pose"), qos.CONTROL), 2
                )
            )
            self.obst_pubs.append(
                self.expect(
                    self.create_publisher(PoseArray, gt.robot(i, "obstacles"), qos.CONTROL), 2
                )
            )
            self.create_subscription(
                TwistStamped, gt.robot(i, "cmd_vel"), self._cmd_callback(i), qos.CONTROL, raw=True
            )
        self.create_subscription(JointState, gt.PROGRESS, self._on_monitor_progress, qos.CONTROL)
        self.monitor_k = 0
        self.monitor_failures = 0  # failures the monitor has acknowledged
        self.held_back = False
        self._t_first = None
        self._last_progress = None
        self.create_timer(0.5, self._watchdog, clock=self.steady)

    def on_start(self) -> None:
        self._t_first = self.steady.now()
        self._publish_status()
        self._publish_step()

    def _publish_status(self) -> None:
        self.status_pub.publish(
            diagnostics.robot_status(self.k, self.dt_ns, self.n, self.failed, self.run_id)
        )

    def _publish_step(self) -> None:
        k, dt_ns = self.k, self.dt_ns
        if self.diagnostics_due(k):
            self.publish_diagnostics(k, robots_alive=int(self.alive.sum()))
        self.clock_pub.publish(Clock(clock=messages.step_time(k, dt_ns)))
        self.poses_pub.publish(messages.pose_array(k, dt_ns, self.p))
        radius = self.cfg.obstacles.sensing_radius + SENSE_MARGIN
        for i in np.nonzero(self.alive)[0]:
            self.pose_pubs[i].publish(messages.pose_stamped(k, dt_ns, self.p[i]))
            count = law.sense_obstacles(*self.p[i], self.obstacles, radius, self._cand, 0)
            real = self.obstacles[self._cand[0, :count]]
            self.obst_pubs[i].publish(self._obstacles_msg(i, k, real))
        self._last_progress = self.steady.now()

    def _obstacles_msg(self, i: int, k: int, real: np.ndarray) -> PoseArray:
        """Robot i's sensed obstacles at step k. The set changes rarely, and building a PoseArray
        in Python costs more than publishing it, so the last one is kept and only restamped while
        it holds."""
        last = self._sensed_cache.get(i)
        if last is None or not np.array_equal(last[0], real):
            last = self._sensed_cache[i] = (real, messages.pose_array(k, self.dt_ns, real))
        last[1].header.stamp = messages.step_time(k, self.dt_ns)
        return last[1]

    def _cmd_callback(self, i: int):
        def on_cmd(data: bytes) -> None:
            try:
                k, v = messages.raw_stamped_xy(
                    data, 6, self.dt_ns
                )  # linear x, y of the TwistStamped
                if k == self.k == self.cfg.steps:
                    return  # the last step's command is expected and never applied
                if not self.alive[i]:
                    raise messages.BadMessage("from_failed_robot", f"robot_{i}")
                messages.check_step(k, self.k)
                got = self.cmds.setdefault(k, {})
                if i in got:
                    raise messages.BadMessage("duplicate", f"cmd_vel of robot_{i} for step {k}")
            except messages.BadMessage as exc:
                self.reject(exc)
                return
            got[i] = v
            self._maybe_advance()

        return on_cmd

    def _maybe_advance(self) -> None:
        got = self.cmds.get(self.k, {})
        if any(self.alive[i] and i not in got for i in range(self.n)):
            return
        self.cmds.pop(self.k, None)
        v = np.stack(
            [got.get(j, np.zeros(2)) for j in range(self.n)]
        )  # a failed robot stands still
        self.p = self.p + self.cfg.dt * v
        self.k += 1
        self._publish_or_hold()

    def _publish_or_hold(self) -> None:
        # Hold while the recorder is far behind (no silent drops), or has not yet seen a failure.
        self.held_back = self.k - self.monitor_k > qos.BACKLOG or self.monitor_failures < len(
            self.failed
        )
        if not self.held_back:
            self._publish_step()

    def _on_monitor_progress(self, msg: JointState) -> None:
        if list(msg.name[:4]) != ["step", "steps", "lambda2", "failures"] or len(msg.position) < 4:
            self.reject(messages.BadMessage("malformed", "monitor progress"))
            return
        step, failures = msg.position[0], msg.position[3]
        # the monitor can be behind the world, never ahead; nor can it know more failures than were
        # declared
        if not (
            np.isfinite(step)
            and np.isfinite(failures)
            and 0 <= step <= self.k
            and 0 <= failures <= len(self.failed)
        ):
            self.reject(messages.BadMessage("future", "monitor progress"))
            return
        self.monitor_k = max(self.monitor_k, int(step))
        self.monitor_failures = max(self.monitor_failures, int(failures))
        if self.held_back:
            self._publish_or_hold()

    def _watchdog(self) -> None:
        if self._last_progress is None or self.k >= self.cfg.steps:
            return
        waited = (self.steady.now() - self._last_progress).nanoseconds * 1e-9
        ros = self.cfg.ros
        got = self.cmds.get(self.k, {})
        missing = [i for i in range(self.n) if self.alive[i] and i not in got]
        if self.held_back:
            if waited > ros.step_timeout:
                self.fail(
                    f"step {self.k}: the monitor is {self.k - self.monitor_k} steps behind and "
                    "has not "
                    f"caught up for {waited:.1f} s; aborting the run"
                )
        elif got and missing and waited > ros.robot_timeout:
            self._declare_failed(missing, waited)
        elif waited > ros.step_timeout:
            self.fail(
                f"step {self.k}: no cmd_vel from robot(s) {missing} for {waited:.1f} s "
                f"(ros.step_timeout = {ros.step_timeout} s); aborting the run"
            )

    def _declare_failed(self, robots: list[int], waited: float) -> None:
        k = self.k
        for i in robots:
            self.alive[i] = False
            self.failed[i] = health.Failure(
                i,
                k + 1,
                f"no cmd_vel for step {k} within ros.robot_timeout = "
                f"{self.cfg.ros.robot_timeout} s",
            )
            self.get_logger().error(
                f"robot_{i} declared failed at step {k} (t = {k * self.cfg.dt:.3f} s) after "
                f"{waited:.1f} s without its cmd_vel: it stands still and leaves the graph"
            )
        if self.alive.sum() < 2:
            self.fail(
                f"step {k}: only {int(self.alive.sum())} robot(s) left; a team needs 2; aborting "
                "the run"
            )
        self._publish_status()
        self._maybe_advance()

    def finish(self) -> None:
        rate = ""
        if self._t_first is not None and self.k:
            wall = (self._last_progress - self._t_first).nanoseconds * 1e-9
            rate = f"; lockstep {self.k / max(wall, 1e-9):.0f} steps/s"
        print(
            f"world: stopped at step {self.k} of {self.cfg.steps}; failed robots "
            f"{sorted(self.failed)}; "
            f"rejected {self.rejected_so_far()}{rate}",
            flush=True,
        )


def main(args=None) -> int:
    return run(WorldNode, args)


if __name__ == "__main__":
    sys.exit(main())
