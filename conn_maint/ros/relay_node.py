"""relay: the radio. Knows the true positions, decides who hears whom (distance <= R), applies the
scenario's disturbance model to the nu values, and delivers to each robot the packets of its current
neighbours, with their true positions and clean consensus variables.

Draws come from ``core.channel`` keyed by (seed, step, sender[, receiver]), so they equal the batch
simulator's whatever the order in which packets arrive.
"""

from __future__ import annotations

import sys

import numpy as np
from geometry_msgs.msg import PoseArray
from sensor_msgs.msg import JointState

from ..core import channel, graph
from . import graph_topics as gt, messages, qos
from .node_base import LockstepNode, run


class RelayNode(LockstepNode):
    def __init__(self):
        super().__init__("relay")
        cfg, n = self.cfg, self.cfg.robots
        self.n = n
        self.key = channel.run_key(cfg.seed)
        self.receivers = np.arange(n)[:, None] if cfg.channel.scope == "link" else channel.SENDER_SCOPE
        self.held = np.full((n, n), cfg.channel.default_value)
        self.poses: dict[int, np.ndarray] = {}
        self.packets: dict[int, dict[int, np.ndarray]] = {}
        self.inbox_pubs = [self.expect(self.create_publisher(JointState, gt.robot(i, "inbox"), qos.RADIO), 2)
                           for i in range(n)]
        self.stats_pub = self.expect(self.create_publisher(JointState, gt.RELAY_STATS, qos.CONTROL), 1)
        self.create_subscription(PoseArray, "/world/poses", self._on_poses, qos.CONTROL)
        for i in range(n):
            self.create_subscription(JointState, gt.robot(i, "packet"), self._on_packet, qos.RADIO)
        self.counts = dict(delivered=0, failed=0, dropped=0, rejected=0, dds_lost=0)
        self.waiting_since: dict[int, object] = {}
        self.create_timer(0.1, self._radio_deadline, clock=self.steady)

    def _on_poses(self, msg: PoseArray) -> None:
        try:
            k = messages.step_of(msg.header.stamp, self.dt_ns)
        except messages.BadMessage:
            self.counts["rejected"] += 1
            return
        p = messages.points_of(msg)
        if p.shape != (self.n, 2) or not np.all(np.isfinite(p)):
            self.counts["rejected"] += 1
            return
        self.poses[k] = p
        self.waiting_since[k] = self.steady.now()
        self._try_deliver(k)

    def _on_packet(self, msg: JointState) -> None:
        try:
            sender, k, vals = messages.parse_packet(msg, self.n)
            if messages.step_of(msg.header.stamp, self.dt_ns) != k:
                raise messages.BadMessage("seq and stamp disagree")
        except messages.BadMessage:
            self.counts["rejected"] += 1
            return
        self.packets.setdefault(k, {})[sender] = vals
        self._try_deliver(k)

    def _radio_deadline(self) -> None:
        """A packet DDS lost (best effort) must not stall the lockstep: deliver without it, and count it."""
        now = self.steady.now()
        for k, since in list(self.waiting_since.items()):
            if (now - since).nanoseconds * 1e-9 > self.cfg.ros.radio_timeout:
                missing = self.n - len(self.packets.get(k, {}))
                self.counts["dds_lost"] += missing
                self.get_logger().warn(f"step {k}: {missing} packet(s) lost in transport; delivering without them")
                self._try_deliver(k, force=True)

    def _try_deliver(self, k: int, force: bool = False) -> None:
        got = self.packets.get(k, {})
        if k not in self.poses or (len(got) < self.n and not force):
            return
        p = self.poses.pop(k)
        self.packets.pop(k, None)
        self.waiting_since.pop(k, None)
        present = np.array([j in got for j in range(self.n)])
        vals = np.stack([got.get(j, np.zeros(5)) for j in range(self.n)])  # (n, [nu, z1, z2, w1, w2])
        nu = vals[:, 0]
        ch = self.cfg.channel
        a = graph.weights(p, self.cfg.radio.range, self.cfg.sigma2)
        in_range = (a > 0.0) & present[None, :]  # a lost packet reaches nobody
        if ch.p_fail > 0.0 or ch.noise_var > 0.0:
            u, g = channel.draws(self.key, k, np.arange(self.n)[None, :], self.receivers)
            recv, usable, held_next = channel.receive(np.broadcast_to(nu[None, :], (self.n, self.n)), u, g, self.held,
                                                      ch.p_fail, ch.noise_var, ch.policy, ch.default_value)
            recv = np.broadcast_to(recv, (self.n, self.n))
            usable = np.broadcast_to(usable, (self.n, self.n))
            if ch.policy == "hold":
                self.held = np.where(in_range, held_next, self.held)
            failed = np.broadcast_to(u < ch.p_fail, (self.n, self.n))
            self.counts["failed"] += int(np.sum(failed & in_range))
            self.counts["dropped"] += int(np.sum(~usable & in_range))
        else:
            recv = np.broadcast_to(nu[None, :], (self.n, self.n))
            usable = np.ones((self.n, self.n), dtype=bool)
        for i in range(self.n):
            nb = np.nonzero(in_range[i])[0]
            rows = np.column_stack([np.full(len(nb), float(k)), recv[i, nb], usable[i, nb].astype(float),
                                    vals[nb, 1:5], p[nb]])
            self.inbox_pubs[i].publish(messages.inbox(k, self.dt_ns, nb, rows))
            self.counts["delivered"] += len(nb)
        if k % 100 == 0 or k == self.cfg.steps:
            self._publish_stats(k)

    def _publish_stats(self, k: int) -> None:
        m = JointState()
        m.header.stamp = messages.step_time(k, self.dt_ns)
        m.header.frame_id = "relay"
        m.name = list(self.counts)
        m.position = [float(v) for v in self.counts.values()]
        self.stats_pub.publish(m)

    def finish(self) -> None:
        print(f"relay: {self.counts}", flush=True)


def main(args=None) -> int:
    return run(RelayNode, args)


if __name__ == "__main__":
    sys.exit(main())
