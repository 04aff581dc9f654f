"""A rogue node for the fault tests: joins a mission's domain and publishes malformed, non-finite,
stale, future, off-grid, foreign-run and unknown-robot messages on every topic the nodes subscribe
to, until killed. It follows /clock so its stale and future stamps sit just around the mission's
current step.

Usage: ROS_DOMAIN_ID=<the mission's> python rogue.py ROBOTS DT
"""

import math
import sys
import time

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseArray, PoseStamped
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from conn_maint.ros import graph_topics as gt
from conn_maint.ros import messages, qos

NAN, INF = math.nan, math.inf


class Rogue(Node):
    def __init__(self, n: int, dt: float):
        super().__init__("rogue")
        self.n, self.dt_ns, self.k = n, int(round(dt * 1e9)), 0
        self.sent = 0
        self.create_subscription(Clock, "/clock", self._on_clock, qos.CONTROL)
        pub = self.create_publisher
        self.pubs = {
            "/world/poses": pub(PoseArray, "/world/poses", qos.CONTROL),
            "/clock": pub(Clock, "/clock", qos.CONTROL),
            gt.PROGRESS: pub(JointState, gt.PROGRESS, qos.CONTROL),
            gt.START: pub(String, gt.START, qos.LATCHED),
            gt.READY: pub(String, gt.READY, qos.LATCHED),
            "/world/robot_status": pub(DiagnosticArray, "/world/robot_status", qos.LATCHED),
            "/diagnostics": pub(DiagnosticArray, "/diagnostics", qos.CONTROL),
        }
        for i in range(n):
            for kind, typ, profile in [
                ("path", PoseArray, qos.CONTROL),
                ("pose", PoseStamped, qos.CONTROL),
                ("obstacles", PoseArray, qos.CONTROL),
                ("packet", JointState, qos.RADIO_OUT),
                ("inbox", JointState, qos.RADIO_OUT),
                ("telemetry", JointState, qos.CONTROL),
            ]:
                self.pubs[gt.robot(i, kind)] = pub(typ, gt.robot(i, kind), profile)

    def _on_clock(self, msg):
        self.k = max(self.k, messages.stamp_ns(msg.clock) // self.dt_ns)

    def _stamps(self):
        """A stale, a future and an off-grid stamp around the current step."""
        k = self.k
        off = messages.step_time(k, self.dt_ns)
        off.nanosec += 1
        return [
            messages.step_time(max(k - 3, 0), self.dt_ns),
            messages.step_time(k + 1000, self.dt_ns),
            off,
        ]

    def _send(self, topic, msg):
        self.pubs[topic].publish(msg)
        self.sent += 1

    def round(self):
        k, dt_ns, n = self.k, self.dt_ns, self.n
        now = messages.step_time(k, dt_ns)
        for which, stamp in zip(("stale", "future", "off_grid"), self._stamps(), strict=True):
            for i in range(n):
                m = messages.pose_array(0, dt_ns, [[0.1, 0.1]])
                m.header.stamp = stamp
                self._send(gt.robot(i, "path"), m)
                m = messages.pose_stamped(0, dt_ns, [0.0, 0.0])
                m.header.stamp = stamp
                self._send(gt.robot(i, "pose"), m)
                m = messages.telemetry(i, 0, dt_ns, [1.0] * 5)
                m.header.stamp = stamp
                self._send(gt.robot(i, "telemetry"), m)
            m = messages.pose_array(0, dt_ns, [[0.0, 0.0]] * n)
            m.header.stamp = stamp
            self._send("/world/poses", m)
            if which != "future":  # the rogue follows /clock itself
                self._send("/clock", Clock(clock=stamp))
        for i in range(n):
            # non-finite values at the current step
            self._send(gt.robot(i, "path"), messages.pose_array(k, dt_ns, [[NAN, 0.0]]))
            self._send(gt.robot(i, "pose"), messages.pose_stamped(k, dt_ns, [INF, 0.0]))
            self._send(gt.robot(i, "obstacles"), messages.pose_array(k, dt_ns, [[NAN, 1.0]]))
            self._send(gt.robot(i, "telemetry"), messages.telemetry(i, k, dt_ns, [NAN] * 5))
            self._send(gt.robot(i, "telemetry"), messages.telemetry(i, k, dt_ns, [-INF] * 5))
            # well formed and of the current step, but of another run: a played-back recording
            # looks like this (geometry messages carry no run id; they are told apart by content)
            self._send(
                gt.robot(i, "telemetry"), messages.telemetry(i, k, dt_ns, [2.0] * 5, "run-x")
            )
            self._send(gt.robot(i, "pose"), messages.pose_stamped(k, dt_ns, [30.0 + i, -40.0]))
            far = messages.pose_array(k, dt_ns, [[500.0, 500.0]])
            self._send(gt.robot(i, "obstacles"), far)
            self._send(gt.robot(i, "path"), messages.pose_array(k, dt_ns, [[7.0, 7.0]] * 2))
            # radio: another run, an unknown robot, wrong lengths, NaN, seq that disagrees with the
            # stamp
            self._send(
                gt.robot(i, "packet"),
                messages.packet(i, k, dt_ns, 9.0, [0, 0], [0, 0], "run-bogus", xy=[0, 0]),
            )
            self._send(
                gt.robot(i, "packet"), messages.packet(i, k, dt_ns, 9.0, [0, 0], [0, 0], xy=[0, 0])
            )
            self._send(
                gt.robot(i, "packet"),
                messages.packet(99, k, dt_ns, 9.0, [0, 0], [0, 0], "run-bogus", xy=[0, 0]),
            )
            bad = messages.packet(i, k, dt_ns, NAN, [0, 0], [0, 0], "run-bogus", xy=[0, 0])
            self._send(gt.robot(i, "packet"), bad)
            short = messages.packet(i, k, dt_ns, 1.0, [0, 0], [0, 0], xy=[0, 0])
            short.position = short.position[:3]
            self._send(gt.robot(i, "packet"), short)
            j = (i + 1) % n
            rows = [[float(k), 5.0, 1.0, 0, 0, 0, 0, 0.0, 0.0]]
            self._send(
                gt.robot(i, "inbox"), messages.inbox(k, dt_ns, [j], np.array(rows), "run-bogus")
            )
            self._send(gt.robot(i, "inbox"), messages.inbox(k, dt_ns, [j], np.array(rows)))
            unknown = messages.inbox(k, dt_ns, [j], np.array(rows))
            unknown.name = [nm.replace(f"robot_{j}", "robot_99") for nm in unknown.name]
            self._send(gt.robot(i, "inbox"), unknown)
            wrong = messages.inbox(k, dt_ns, [j], np.array(rows))
            wrong.position = wrong.position[:-2]
            self._send(gt.robot(i, "inbox"), wrong)
            nan = messages.inbox(k, dt_ns, [j], np.array([[float(k), NAN, 1.0, 0, 0, 0, 0, 0, 0]]))
            self._send(gt.robot(i, "inbox"), nan)
        self._send(
            "/world/poses", messages.pose_array(k, dt_ns, [[0.0, 0.0]] * (n - 1))
        )  # wrong length
        self._send("/world/poses", messages.pose_array(k, dt_ns, [[NAN, 0.0]] * n))
        other = [[10.0 * j, -3.0] for j in range(n)]  # another run's team at this very step
        self._send("/world/poses", messages.pose_array(k, dt_ns, other))
        prog = JointState(
            name=["step", "steps", "lambda2", "failures"], position=[k + 10_000.0, 1.0, 1.0, 0.0]
        )
        self._send(gt.PROGRESS, prog)
        self._send(
            gt.PROGRESS,
            JointState(name=["step", "steps", "lambda2", "failures"], position=[NAN] * 4),
        )
        self._send(gt.PROGRESS, JointState(name=["x"], position=[1.0]))
        self._send(gt.START, String(data="start run=run-bogus"))
        self._send(gt.READY, String(data="/world run=run-bogus"))
        # another run declaring every robot failed; a status of the wrong size
        status = DiagnosticArray()
        status.header.stamp = now
        status.status = [
            DiagnosticStatus(
                name=f"robot_{i}",
                level=DiagnosticStatus.ERROR,
                message="rogue",
                values=[
                    KeyValue(key="run_id", value="run-bogus"),
                    KeyValue(key="left_graph_at_step", value="0"),
                ],
            )
            for i in range(n)
        ]
        self._send("/world/robot_status", status)
        status = DiagnosticArray()
        status.status = [DiagnosticStatus(name="robot_0")]
        self._send("/world/robot_status", status)
        diag = DiagnosticArray()
        diag.header.stamp = now
        diag.status = [
            DiagnosticStatus(
                name="robot_99",
                values=[
                    KeyValue(key="run_id", value="run-bogus"),
                    KeyValue(key="step", value=str(k)),
                ],
            )
        ]
        self._send("/diagnostics", diag)

    def flood(self, topic: str, seconds: float) -> None:
        """As many stale messages on ``topic`` as this process can send, for ``seconds``."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            rclpy.spin_once(self, timeout_sec=0.0)
            stale = messages.step_time(max(self.k - 3, 0), self.dt_ns)
            if topic == "/clock":
                msg = Clock(clock=stale)
            else:
                msg = messages.pose_array(0, self.dt_ns, [[0.0, 0.0]] * 2)
                msg.header.stamp = stale
            for _ in range(200):
                self._send(topic, msg)
        print(f"rogue: sent {self.sent}", flush=True)


def main():
    n, dt = int(sys.argv[1]), float(sys.argv[2])
    rclpy.init()
    node = Rogue(n, dt)
    if len(sys.argv) > 3:  # rogue.py N DT --flood TOPIC SECONDS
        try:
            node.flood(sys.argv[4], float(sys.argv[5]))
        finally:
            node.destroy_node()
            rclpy.try_shutdown()
        return
    try:
        while True:
            rclpy.spin_once(node, timeout_sec=0.0)
            node.round()
            print(f"rogue: sent {node.sent}", flush=True)
            end = time.monotonic() + 0.2
            while time.monotonic() < end:
                rclpy.spin_once(node, timeout_sec=0.05)
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
