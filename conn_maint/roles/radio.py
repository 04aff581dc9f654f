"""The radio's computation at a tick (the relay node's): who hears whom at the true positions, what
arrives and how corrupted (``core.channel``, the draws the batch simulator makes), and each
receiver's inbox entries (``recording.wire.ENTRY``: the fields of conn_maint_interfaces'
InboxEntry)."""

from __future__ import annotations

import numpy as np

from ..core import channel, graph
from ..recording import wire


class Radio:
    """The channel state of a team between ticks, and the tick itself."""

    def __init__(self, cfg):
        self.cfg, self.n = cfg, cfg.robots
        self.key = tuple(np.uint64(x) for x in channel.run_key(cfg.seed))
        # reading gradient_noise: the noise goes to the robots' gradients, none to the nu sent
        gradient = cfg.receiver.estimator_input == "gradient_noise"
        self.noise_sd = 0.0 if gradient else float(np.sqrt(cfg.channel.noise_var))
        self.chp = channel.ChannelParams.from_config(cfg)
        self.state = channel.radio_state(self.n, self.chp)  # ring, last, bad, held
        self.lost = 0

    def tick(self, k: int, p: np.ndarray, got: dict[int, np.ndarray], members: list[int]):
        """Radio tick k: the packets ``got`` (robot -> nu, z1, z2, w1, w2, ...) sent from the true
        positions ``p (N, 2)``; a robot absent from ``got`` or ``members`` (the robots still in
        the graph) is heard by nobody. Returns [(receiver, entries (m,) of wire.ENTRY)] for every
        member."""
        present = np.array([j in got and j in members for j in range(self.n)])
        sent = np.zeros((self.n, channel.PACKET))
        for j, vals in got.items():  # nu, z1, z2, w1, w2 as robot j sent them; where it is
            sent[j, : channel.X] = vals[: channel.X]
        sent[:, channel.X :] = p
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
        self.lost += int(np.sum(r.listed & ~r.arrived))
        return [(i, _inbox_entries(r, i)) for i in members]


def _inbox_entries(r: channel.Delivery, i: int) -> np.ndarray:
    """Receiver i's inbox: every neighbour it has heard from, in range, by sender."""
    nb = np.nonzero(r.listed[i])[0]
    e = wire.inbox_entries(len(nb))
    held = r.held[i, nb]
    e["sender"] = nb
    e["seq"] = r.seq[i, nb]
    e["arrived"] = r.arrived[i, nb]
    e["nu"] = np.where(r.arrived[i, nb], r.value[i, nb], 0.0)
    e["nu_sent"] = held[:, channel.NU]
    e["z"] = held[:, channel.Z1 : channel.Z2 + 1]
    e["w"] = held[:, channel.W1 : channel.W2 + 1]
    e["position"][:, :2] = held[:, channel.X : channel.Y + 1]
    return e
