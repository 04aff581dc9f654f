"""relay: the radio. Knows the true positions, decides who hears whom (distance <= R), whether each
nu value arrives and how corrupted (``core.channel``), and delivers to each robot the packets of
its current neighbours, with their true positions and clean consensus variables. A lost nu is
flagged (``arrived`` 0), never replaced: the robot's receiver policy decides what to make of it.

Draws come from ``core.channel`` keyed by (seed, step, sender[, receiver]), so they equal the batch
simulator's whatever the order in which packets arrive. A robot the world declared failed
(``/world/robot_status``) is heard by nobody and gets no inbox from the step it left the graph.
"""

from __future__ import annotations

import sys

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseArray
from sensor_msgs.msg import JointState

from .. import warmup
from ..core import channel, graph
from ..recording import health
from . import graph_topics as gt
from . import messages, qos
from .node_base import LockstepNode, run

NEVER = np.iinfo(np.int64).max


class RelayNode(LockstepNode):
    def __init__(self):
        super().__init__("relay")
        warmup.warm_up_relay(
            self.cfg
        )  # compiled code loaded (or compiled) before ready, not mid-step
        cfg, n = self.cfg, self.cfg.robots
        self.n = n
        self.key = tuple(np.uint64(x) for x in channel.run_key(cfg.seed))
        self.noise_sd = float(np.sqrt(cfg.channel.noise_var))
        self.chp = channel.ChannelParams.from_config(cfg)
        self.state = channel.radio_state(n, self.chp)  # ring, last, bad, held
        self.receivers = (
            np.arange(n)[:, None] if cfg.channel.scope == "link" else channel.SENDER_SCOPE
        )
        self.next = 0  # the step being gathered: lockstep never has two in flight at the relay
        self.poses: np.ndarray | None = None
        self.packets: dict[int, np.ndarray] = {}
        self.left_graph_at = np.full(n, NEVER)
        self.inbox_pubs = [
            self.expect(self.create_publisher(JointState, gt.robot(i, "inbox"), qos.RADIO), 2)
            for i in range(n)
        ]
        self.create_subscription(PoseArray, "/world/poses", self._on_poses, qos.CONTROL, raw=True)
        self.create_subscription(
            DiagnosticArray, health.ROBOT_STATUS, self._on_status, qos.LATCHED
        )
        for i in range(n):
            self.create_subscription(
                JointState, gt.robot(i, "packet"), self._packet_callback(i), qos.RADIO
            )
        self.counts = dict(delivered=0, lost=0, dds_lost=0)
        self.waiting_since = None
        self.create_timer(0.1, self._radio_deadline, clock=self.steady)

    def _on_status(self, msg: DiagnosticArray) -> None:
        try:
            failed = health.failures_of(msg, self.n, self.run_id)
        except health.BadHealth:
            self.reject(messages.BadMessage("foreign_run", "robot status"))
            return
        for i, f in failed.items():
            self.left_graph_at[i] = min(self.left_graph_at[i], f.left_graph_at_step)
        self._try_deliver()

    def _on_poses(self, data: bytes) -> None:
        try:
            k, p = messages.raw_points(data, self.dt_ns, self.n)
            messages.check_step(k, self.next)
            if self.poses is not None:
                raise messages.BadMessage("duplicate", f"poses of step {self.next}")
        except messages.BadMessage as exc:
            self.reject(exc)
            return
        self.poses = p
        self.waiting_since = self.steady.now()
        self._try_deliver()

    def _packet_callback(self, i: int):
        def on_packet(msg: JointState) -> None:
            try:
                sender, k, vals = messages.parse_packet(msg, self.n, self.run_id)
                if sender != i:
                    raise messages.BadMessage(
                        "unknown_robot", f"robot_{sender}'s packet on robot_{i}'s topic"
                    )
                if messages.step_of(msg.header.stamp, self.dt_ns) != k:
                    raise messages.BadMessage("malformed", "seq and stamp disagree")
                messages.check_step(k, self.next)
                if k >= self.left_graph_at[i]:
                    raise messages.BadMessage("from_failed_robot", f"robot_{i}")
                if i in self.packets:
                    raise messages.BadMessage("duplicate", f"robot_{i}'s packet for step {k}")
            except messages.BadMessage as exc:
                self.reject(exc)
                return
            self.packets[i] = vals
            self._try_deliver()

        return on_packet

    def _radio_deadline(self) -> None:
        """A packet DDS lost (best effort) must not stall the lockstep: deliver without it, and
        count it."""
        if self.waiting_since is None:
            return
        if (
            self.steady.now() - self.waiting_since
        ).nanoseconds * 1e-9 > self.cfg.ros.radio_timeout:
            missing = [j for j in self._in_graph() if j not in self.packets]
            self.counts["dds_lost"] += len(missing)
            self.get_logger().warn(
                f"step {self.next}: packet(s) of robot(s) {missing} not received; "
                "delivering without them"
            )
            self._try_deliver(force=True)

    def _in_graph(self) -> list[int]:
        return [j for j in range(self.n) if self.next < self.left_graph_at[j]]

    def _try_deliver(self, force: bool = False) -> None:
        k, got = self.next, self.packets
        members = self._in_graph()
        if self.poses is None or (not force and any(j not in got for j in members)):
            return
        p, self.poses, self.packets, self.waiting_since = self.poses, None, {}, None
        self.next = k + 1
        present = np.array([j in got and j in members for j in range(self.n)])
        sent = np.zeros((self.n, channel.PACKET))
        for j, vals in got.items():  # nu, z1, z2, w1, w2 as robot j sent them; where it is
            sent[j, : channel.X] = vals
        sent[:, channel.X :] = p
        # a lost packet (or a failed robot) reaches nobody
        a = graph.weights(p, self.cfg.radio.range, self.cfg.sigma2) * present[None, :]
        r = channel.deliver(
            self.chp,
            self.key,
            k,
            self.cfg.radio_steps,
            self.cfg.channel.p_fail,
            self.noise_sd,
            sent,
            a,
            self.state,
        )
        self.counts["lost"] += int(np.sum(r.listed & ~r.arrived))
        if self.diagnostics_due(k):
            self.publish_diagnostics(k, **self.counts)
        for i in members:
            nb = np.nonzero(r.listed[i])[0]
            rows = np.column_stack(
                [
                    r.seq[i, nb],
                    r.arrived[i, nb],
                    np.where(r.arrived[i, nb], r.value[i, nb], 0.0),
                    r.held[i, nb, channel.NU :],
                ]
            )
            self.inbox_pubs[i].publish(messages.inbox(k, self.dt_ns, nb, rows, self.run_id))
            self.counts["delivered"] += len(nb)

    def finish(self) -> None:
        print(f"relay: {self.counts}; rejected {self.rejected_so_far()}", flush=True)


def main(args=None) -> int:
    return run(RelayNode, args)


if __name__ == "__main__":
    sys.exit(main())
