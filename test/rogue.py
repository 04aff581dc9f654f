"""A rogue node for the fault tests: joins a mission's domain and publishes malformed, non-finite,
stale, future, off-grid, foreign-run and unknown-robot messages on every topic the nodes subscribe
to (in the default namespace), until killed. It follows /clock so its stale and future stamps
sit just around the mission's current step.

Usage: ROS_DOMAIN_ID=<the mission's> python rogue.py ROBOTS DT RUN_ID

The run id is not secret (README): the rogue uses the mission's own for messages that any node
must refuse by their content (stale, future or off-grid stamps, non-finite values, unknown
robots, cut bytes), and another run's id (or none) for well-formed ones of the current step.
What it does not do is what no check can tell apart without SROS 2: a well-formed message of the
current step, with the run's id, that agrees with the run's content.
"""

import math
import sys
import time

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseArray
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String

from conn_maint.recording import cdr, wire
from conn_maint.ros import graph_topics as gt
from conn_maint.ros import messages, qos
from conn_maint_interfaces.msg import Inbox, Packet, Perception, Progress, Telemetry

NAN, INF = math.nan, math.inf
RUNS = ("run-bogus", "")  # another run's id, and none


class Rogue(Node):
    def __init__(self, n: int, dt: float, run: str):
        super().__init__("rogue")
        self.n, self.dt_ns, self.k, self.run = n, int(round(dt * 1e9)), 0, run
        self.sent = 0
        self.create_subscription(Clock, "/clock", self._on_clock, qos.CONTROL)
        pub = self.create_publisher
        self.pubs = {
            gt.POSES: pub(PoseArray, gt.POSES, qos.CONTROL),
            "/clock": pub(Clock, "/clock", qos.CONTROL),
            gt.PROGRESS: pub(Progress, gt.PROGRESS, qos.CONTROL),
            gt.START: pub(String, gt.START, qos.LATCHED),
            gt.READY: pub(String, gt.READY, qos.LATCHED),
            gt.ROBOT_STATUS: pub(DiagnosticArray, gt.ROBOT_STATUS, qos.LATCHED),
            "/diagnostics": pub(DiagnosticArray, "/diagnostics", qos.CONTROL),
        }
        for i in range(n):
            for kind, typ, profile in [
                ("perception", Perception, qos.CONTROL),
                ("packet", Packet, qos.RADIO_OUT),
                ("inbox", Inbox, qos.RADIO_OUT),
                ("telemetry", Telemetry, qos.CONTROL),
            ]:
                self.pubs[gt.robot(i, kind)] = pub(typ, gt.robot(i, kind), profile)

    def _on_clock(self, msg):
        self.k = max(self.k, messages.stamp_ns(msg.clock) // self.dt_ns)

    def _stamps(self):
        """A stale, a future and an off-grid stamp around the current step (ns)."""
        k = self.k
        return [max(k - 3, 0) * self.dt_ns, (k + 1000) * self.dt_ns, k * self.dt_ns + 1]

    def _send(self, topic, msg):
        self.pubs[topic].publish(msg)
        self.sent += 1

    def round(self):
        k, dt_ns, n = self.k, self.dt_ns, self.n
        t = k * dt_ns
        for which, stamp in zip(("stale", "future", "off_grid"), self._stamps(), strict=True):
            for i in range(n):
                for run in (self.run, *RUNS):
                    perceived = wire.encode_perception(stamp, run, i, [0, 0], [])
                    self._send(gt.robot(i, "perception"), perceived)
                    path = [[0.1, 0.1]] * 2
                    tel = wire.encode_telemetry(stamp, run, i, 1.0, [1, 1], [1, 1], path)
                    self._send(gt.robot(i, "telemetry"), tel)
                    seq = stamp // dt_ns
                    packet = wire.encode_packet(stamp, run, seq, i, 1.0, [0, 0], [0, 0], [0, 0])
                    self._send(gt.robot(i, "packet"), packet)
            self._send(gt.POSES, cdr.encode_pose_array(stamp, "map", np.zeros((n, 2))))
            if which != "future":  # the rogue follows /clock itself
                clock = Clock()
                clock.clock.sec, clock.clock.nanosec = divmod(stamp, 1_000_000_000)
                self._send("/clock", clock)
        for i in range(n):
            self._robot_round(i, k, t)
        self._send(gt.POSES, cdr.encode_pose_array(t, "map", np.zeros((n - 1, 2))))  # length
        self._send(gt.POSES, cdr.encode_pose_array(t, "map", np.full((n, 2), NAN)))
        other = np.array([[10.0 * j, -3.0] for j in range(n)])  # another run's team, now
        self._send(gt.POSES, cdr.encode_pose_array(t, "map", other))
        for run in RUNS:
            self._send(gt.PROGRESS, wire.encode_progress(t, run, k + 10_000, 1, 1.0, 0))
        self._send(gt.PROGRESS, b"\x00\x01\x00\x00" + bytes(7))  # not a Progress
        self._send(gt.START, String(data="start run=run-bogus"))
        self._send(gt.READY, String(data="/world run=run-bogus"))
        self._health_round(k)

    def _robot_round(self, i: int, k: int, t: int) -> None:
        """Messages of the current step for robot i that no node may use: another run's (a
        played-back recording looks like this); with the run's own id, non-finite values, an
        unknown robot, a cut message, a seq that disagrees with its stamp."""
        j, run = (i + 1) % self.n, self.run
        for other in RUNS:
            far = wire.encode_perception(t, other, i, [30.0 + i, -40], [[500.0, 500]])
            self._send(gt.robot(i, "perception"), far)
            tel = wire.encode_telemetry(t, other, i, 2.0, [2, 2], [2, 2], [[7.0, 7.0]] * 2)
            self._send(gt.robot(i, "telemetry"), tel)
            packet = wire.encode_packet(t, other, k, i, 9.0, [0, 0], [0, 0], [0, 0])
            self._send(gt.robot(i, "packet"), packet)
            e = wire.inbox_entries(1)
            e["sender"], e["seq"], e["arrived"], e["nu"] = j, k, 1, 5.0
            self._send(gt.robot(i, "inbox"), wire.encode_inbox(t, other, i, e))
        nan = wire.encode_perception(t, run, i, [NAN, 0], [[INF, 0]])
        self._send(gt.robot(i, "perception"), nan)
        nan = wire.encode_telemetry(t, run, i, NAN, [0, 0], [0, 0], [[NAN, 0]] * 2)
        self._send(gt.robot(i, "telemetry"), nan)
        for robot, seq, nu in ((99, k, 1.0), (i, k + 1, 1.0), (i, k, NAN)):
            packet = wire.encode_packet(t, run, seq, robot, nu, [0, 0], [0, 0], [0, 0])
            self._send(gt.robot(i, "packet"), packet)
        self._send(gt.robot(i, "packet"), packet[:-4])
        e = wire.inbox_entries(2)
        e["sender"], e["seq"] = [j, 99], k
        self._send(gt.robot(i, "inbox"), wire.encode_inbox(t, run, i, e))
        e["sender"], e["nu"] = [j, (j + 1) % self.n], NAN
        self._send(gt.robot(i, "inbox"), wire.encode_inbox(t, run, i, e))
        self._send(gt.robot(i, "inbox"), wire.encode_inbox(t, run, i, e)[:-9])

    def _health_round(self, k: int) -> None:
        """Another run declaring every robot failed; a status of the wrong size; the counters of a
        robot that is not in the team."""
        now = messages.step_time(k, self.dt_ns)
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
            for i in range(self.n)
        ]
        self._send(gt.ROBOT_STATUS, status)
        status = DiagnosticArray()
        status.status = [DiagnosticStatus(name="robot_0")]
        self._send(gt.ROBOT_STATUS, status)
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
            t = messages.stamp_ns(stale)
            if topic == "/clock":
                msg = Clock(clock=stale)
            elif topic.endswith("telemetry"):  # the run's own, stale: read before it is refused
                msg = wire.encode_telemetry(t, self.run, 0, 1.0, [0, 0], [0, 0], [[0, 0]] * 2)
            else:
                msg = cdr.encode_pose_array(t, "map", np.zeros((2, 2)))
            for _ in range(200):
                self._send(topic, msg)
        print(f"rogue: sent {self.sent}", flush=True)


def main():
    n, dt, run = int(sys.argv[1]), float(sys.argv[2]), sys.argv[3]
    rclpy.init()
    node = Rogue(n, dt, run)
    if len(sys.argv) > 4:  # rogue.py N DT RUN --flood TOPIC SECONDS
        try:
            node.flood(sys.argv[5], float(sys.argv[6]))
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
