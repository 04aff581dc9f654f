"""relay: the radio. Knows the true positions, decides who hears whom (distance <= R), whether each
nu value arrives and how corrupted (``core.channel``), and delivers to each robot the packets of
its current neighbours, with their true positions and clean consensus variables. A lost nu is
flagged (``arrived`` 0), never replaced: the robot's receiver policy decides what to make of it.

It ticks with the radio, every M = radio.period / dt steps. Draws come from ``core.channel`` keyed
by (seed, step, sender[, receiver]), so they equal the batch simulator's whatever the order in
which packets arrive. A robot the world declared failed
(``world/robot_status``) is heard by nobody and gets no inbox from the step it left the graph.
"""

from __future__ import annotations

import sys

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.serialization import deserialize_message

from .. import warmup
from ..core import channel, scenario
from ..recording import health, wire
from ..roles.radio import Radio
from . import graph_topics as gt
from . import messages
from .node_base import ALONE_HELP, LockstepNode, help_requested, run

NEVER = np.iinfo(np.int64).max


class RelayNode(LockstepNode):
    """The radio's node: packets and poses in, inboxes out; when a tick is delivered is its
    trigger's business (``LockstepDelivery``, or ``TimerDelivery`` in ``ros.mode = async``)."""

    def __init__(self, **node_kwargs):
        super().__init__("relay", role="relay", **node_kwargs)
        # compiled code loaded (or compiled) before ready, not mid-step
        warmup.warm_up_relay(self.cfg)
        cfg, n = self.cfg, self.cfg.robots
        self.n = n
        self.radio = Radio(cfg)
        self.left_graph_at = np.full(n, NEVER)
        self.counts = dict(delivered=0, lost=0)
        self.declared_failed: set[int] = set()  # robots the world declared failed, whenever
        self.inbox_pubs = [self.publisher(self.topic(gt.robot(i, "inbox"))) for i in range(n)]
        self.trigger = (TimerDelivery if cfg.ros.mode == "async" else LockstepDelivery)(self)
        self.subscribe(self.topic(gt.POSES), self._on_poses)
        self.subscribe(self.topic(gt.ROBOT_STATUS), self._on_status)
        for i in range(n):
            self.subscribe(self.topic(gt.robot(i, "packet")), self._packet_callback(i))

    def on_start(self) -> None:
        self.trigger.on_start()

    def _on_status(self, data: bytes) -> None:
        try:
            msg = deserialize_message(data, DiagnosticArray)
            failed = health.failures_of(msg, self.n, self.run_id)
        except health.BadHealth:
            self.reject(messages.BadMessage("foreign_run", "robot status"))
            return
        for i, f in failed.items():
            self.left_graph_at[i] = min(self.left_graph_at[i], f.left_graph_at_step)
            self.declared_failed.add(i)
        self.trigger.on_status()

    def _on_poses(self, data: bytes) -> None:
        try:
            k, p = messages.raw_points(data, self.dt_ns, self.n)
            self.trigger.on_poses(k, p)
        except messages.BadMessage as exc:
            self.reject(exc)

    def _packet_callback(self, i: int):
        def on_packet(data: bytes) -> None:
            try:
                m = messages.parse_packet(data, self.n, self.run_id, i, self.dt_ns)
                if m.seq >= self.left_graph_at[i]:
                    raise messages.BadMessage("from_failed_robot", f"robot_{i}")
                # nu, z1, z2, w1, w2 and where it sends from (channel.PACKET)
                vals = np.array([m.nu, *m.z, *m.w, *m.position[:2]])
                self.trigger.on_packet(i, m.seq, vals)
            except messages.BadMessage as exc:
                self.reject(exc)

        return on_packet

    def in_graph(self, k: int) -> list[int]:
        return [j for j in range(self.n) if k < self.left_graph_at[j]]

    def deliver(self, k: int, p: np.ndarray, got: dict[int, np.ndarray]) -> None:
        """Radio tick k: the packets ``got`` (robot -> nu, z1, z2, w1, w2) sent from positions
        ``p`` through the channel, and each robot still in the graph its inbox."""
        inboxes = self.radio.tick(k, p, got, self.in_graph(k))
        self.counts["lost"] = self.radio.lost
        for i, entries in inboxes:
            self.inbox_pubs[i].publish(wire.encode_inbox(k * self.dt_ns, self.run_id, i, entries))
            self.counts["delivered"] += len(entries)
        if self.diagnostics_due(k):  # after the tick's inboxes: off the robots' critical path
            self.publish_diagnostics(k, **self.counts)

    def finish(self) -> None:
        print(f"relay: {self.counts}; rejected {self.rejected_so_far()}", flush=True)


class LockstepDelivery:
    """Tick k is delivered once world/poses(k) and the packet(k) of every robot in the graph are
    in, however long that takes: packets are read reliably (``qos.radio_in``), so one is late,
    never lost, while its robot lives. A robot the world declared failed is not waited for (its
    process is gone: the packet it had still to send never comes).

    world/poses carries no run id (composed with the world, the relay takes it from the world
    itself). The poses used are those every packet (which does) agrees with: a robot sends where
    it is, so poses of another run (a recording played into the domain) are told apart and
    dropped as foreign_run, even when they arrive first."""

    MAX_CANDIDATES = 8  # poses of one tick kept while the packets are not all in

    def __init__(self, relay: RelayNode):
        self.relay = relay
        self.next = 0  # the tick being gathered: lockstep never has two in flight at the relay
        self.poses: list[np.ndarray] = []  # candidates for tick `next`
        self.packets: dict[int, np.ndarray] = {}

    def on_start(self) -> None:
        pass

    def on_status(self) -> None:
        self._try_deliver()

    def on_poses(self, k: int, p: np.ndarray) -> None:
        messages.check_step(k, self.next)
        if len(self.poses) >= self.MAX_CANDIDATES:
            raise messages.BadMessage("duplicate", f"poses of step {self.next}")
        self.poses.append(p)
        self._try_deliver()

    def on_packet(self, i: int, k: int, vals: np.ndarray) -> None:
        messages.check_step(k, self.next)
        if i in self.packets:
            raise messages.BadMessage("duplicate", f"robot_{i}'s packet for step {k}")
        self.packets[i] = vals
        self._try_deliver()

    def _try_deliver(self) -> None:
        relay, k, got = self.relay, self.next, self.packets
        awaited = [j for j in relay.in_graph(k) if j not in relay.declared_failed]
        if not self.poses or any(j not in got for j in awaited):
            return
        # only the robots awaited: one the world declared failed stands still in the poses from
        # the step it was declared at, while a packet it sent before dying says where it went
        agree = [p for p in self.poses if self._agrees(p, got, awaited)]
        for _ in range(len(self.poses) - len(agree)):
            relay.reject(messages.BadMessage("foreign_run", f"poses of step {k}"))
        if not agree:
            self.poses = []
            return  # the real ones are still to come
        self.poses, self.packets = [], {}
        self.next = k + relay.ticks.period
        relay.deliver(k, agree[0], got)

    @staticmethod
    def _agrees(p: np.ndarray, got: dict[int, np.ndarray], awaited) -> bool:
        """Every awaited robot is where its packet says it is (the same doubles: the world moved
        it to the end of its path, the robot sent that)."""
        return all(np.array_equal(p[j], got[j][channel.X :]) for j in awaited)


class TimerDelivery:
    """``ros.mode = async``: a radio tick every radio period on the relay's own wall clock, with
    the newest packet of each robot and the newest world/poses, whatever their age."""

    def __init__(self, relay: RelayNode):
        self.relay = relay
        self.k = 0
        self.poses = scenario.generate(relay.cfg).positions  # where the world starts them
        self.poses_k = -1
        self.packets: dict[int, tuple[int, np.ndarray]] = {}

    def on_start(self) -> None:
        # Half a period out of phase with the robots and the world (who tick at the start): the
        # packets of a tick are in when it goes out, and its inboxes before the robots' next.
        relay = self.relay
        self._phase = relay.create_timer(relay.cfg.radio_tick / 2, self._first, clock=relay.steady)

    def _first(self) -> None:
        self._phase.cancel()
        self.relay.destroy_timer(self._phase)
        self.relay.create_timer(self.relay.cfg.radio_tick, self._tick, clock=self.relay.steady)
        self._tick()

    def on_status(self) -> None:
        pass

    def on_poses(self, k: int, p: np.ndarray) -> None:
        if k <= self.poses_k:
            raise messages.BadMessage("stale", f"poses of step {k}")
        self.poses, self.poses_k = p, k

    def on_packet(self, i: int, k: int, vals: np.ndarray) -> None:
        if i in self.packets and k <= self.packets[i][0]:
            raise messages.BadMessage("stale", f"robot_{i}'s packet of step {k}")
        self.packets[i] = (k, vals)

    def _tick(self) -> None:
        relay = self.relay
        if self.k > relay.cfg.steps:
            return
        relay.deliver(self.k, self.poses, {j: vals for j, (_, vals) in self.packets.items()})
        self.k += relay.ticks.period


def main(args=None) -> int:
    if help_requested(args, __doc__, "relay_node", ALONE_HELP):
        return 0
    return run(RelayNode, args)


if __name__ == "__main__":
    sys.exit(main())
