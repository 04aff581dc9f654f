"""world: owns simulated time and the robots' true positions; integrates p_dot = u.

Lockstep: publishes step k (``/clock``, ``/world/poses``, each robot's ``pose`` and sensed ``obstacles``),
then waits for every robot's ``cmd_vel`` stamped k, integrates with forward Euler (as the batch
simulator does) and publishes step k+1. After the last step it publishes the final poses and waits
to be shut down. A watchdog aborts the run when a step waits longer than ``ros.step_timeout``.
"""

from __future__ import annotations

import sys

import numpy as np
from geometry_msgs.msg import PoseArray, PoseStamped, TwistStamped
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from ..core import control, scenario
from . import graph_topics as gt, messages, qos
from .node_base import LockstepNode, run


class WorldNode(LockstepNode):
    def __init__(self):
        super().__init__("world")
        cfg = self.cfg
        sc = scenario.generate(cfg)
        self.p = sc.positions.copy()
        self.obstacles = sc.obstacles
        self.n = cfg.robots
        self.k = 0
        self.cmds: dict[int, dict[int, np.ndarray]] = {}
        self.clock_pub = self.expect(self.create_publisher(Clock, "/clock", qos.CONTROL), 1)
        self.poses_pub = self.expect(self.create_publisher(PoseArray, "/world/poses", qos.CONTROL), 2)
        self.pose_pubs, self.obst_pubs = [], []
        for i in range(self.n):
            # each robot and the monitor subscribe
            self.pose_pubs.append(self.expect(self.create_publisher(PoseStamped, gt.robot(i, "pose"), qos.CONTROL), 2))
            self.obst_pubs.append(self.expect(
                self.create_publisher(PoseArray, gt.robot(i, "obstacles"), qos.CONTROL), 2))
            self.create_subscription(TwistStamped, gt.robot(i, "cmd_vel"), self._cmd_callback(i), qos.CONTROL)
        self.create_subscription(JointState, gt.PROGRESS, self._on_monitor_progress, qos.CONTROL)
        self.monitor_k = 0
        self.held_back = False
        self.rejected = 0
        self._t_first = None
        self._last_progress = None
        self.create_timer(0.5, self._watchdog, clock=self.steady)

    def on_start(self) -> None:
        self._t_first = self.steady.now()
        self._publish_step()

    def _publish_step(self) -> None:
        k, dt_ns = self.k, self.dt_ns
        self.clock_pub.publish(Clock(clock=messages.step_time(k, dt_ns)))
        self.poses_pub.publish(messages.pose_array(k, dt_ns, self.p))
        sensed = control.obstacle_candidates(self.p, self.obstacles, self.cfg.obstacles.sensing_radius)
        for i in range(self.n):
            self.pose_pubs[i].publish(messages.pose_stamped(k, dt_ns, self.p[i]))
            real = sensed[i][sensed[i, :, 0] < control.FAR_AWAY]
            self.obst_pubs[i].publish(messages.pose_array(k, dt_ns, real))
        self._last_progress = self.steady.now()

    def _cmd_callback(self, i: int):
        def on_cmd(msg: TwistStamped) -> None:
            try:
                k = messages.step_of(msg.header.stamp, self.dt_ns)
            except messages.BadMessage:
                self.rejected += 1
                return
            v = np.array([msg.twist.linear.x, msg.twist.linear.y])
            if k != self.k or not np.all(np.isfinite(v)) or self.k >= self.cfg.steps:
                self.rejected += k != self.cfg.steps  # step n's command is expected and ignored
                return
            got = self.cmds.setdefault(k, {})
            got[i] = v
            if len(got) == self.n:
                del self.cmds[k]
                self.p = self.p + self.cfg.dt * np.stack([got[j] for j in range(self.n)])
                self.k += 1
                if self.k - self.monitor_k > qos.BACKLOG:
                    self.held_back = True  # let the recorder catch up rather than lose messages
                else:
                    self._publish_step()
        return on_cmd

    def _on_monitor_progress(self, msg: JointState) -> None:
        if msg.name[:1] == ["step"] and msg.position:
            self.monitor_k = max(self.monitor_k, int(msg.position[0]))
        if self.held_back and self.k - self.monitor_k <= qos.BACKLOG:
            self.held_back = False
            self._publish_step()

    def _watchdog(self) -> None:
        if self._last_progress is None or self.k >= self.cfg.steps:
            return
        waited = (self.steady.now() - self._last_progress).nanoseconds * 1e-9
        if waited > self.cfg.ros.step_timeout:
            if self.held_back:
                self.fail(f"step {self.k}: the monitor is {self.k - self.monitor_k} steps behind and has not "
                          f"reported for {waited:.1f} s; aborting the run")
            missing = sorted(set(range(self.n)) - set(self.cmds.get(self.k, {})))
            self.fail(f"step {self.k}: no cmd_vel from robot(s) {missing} for {waited:.1f} s "
                      f"(ros.step_timeout = {self.cfg.ros.step_timeout} s); aborting the run")

    def finish(self) -> None:
        rate = ""
        if self._t_first is not None and self.k:
            wall = (self._last_progress - self._t_first).nanoseconds * 1e-9
            rate = f"; lockstep {self.k / max(wall, 1e-9):.0f} steps/s"
        print(f"world: stopped at step {self.k} of {self.cfg.steps}; rejected {self.rejected} commands{rate}",
              flush=True)


def main(args=None) -> int:
    return run(WorldNode, args)


if __name__ == "__main__":
    sys.exit(main())
