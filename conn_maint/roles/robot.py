"""Robot i's own computation at a radio tick: its receiver policy on its inbox, then M steps of its
law with that inbox held (the functions the batch kernel calls for every robot)."""

from __future__ import annotations

import numpy as np

from ..core import channel, law, node_tick, receivers, scenario
from ..core.jit import owned
from ..recording import wire

EMPTY_INBOX = wire.inbox_entries(0)  # an inbox that lists nobody


# [m] a robot is sent the obstacles this much beyond its sensing radius: a superset of what its law
# counts whatever the rounding of the distance test (the law adds exact zeros for the others)
SENSE_MARGIN = 1e-6


def sense_horizon(cfg) -> float:
    """How far from a robot's pose at a tick the world sends it obstacles: its sensing radius,
    plus ros.sense_margin when it moves between ticks (radio period above dt)."""
    margin = cfg.ros.sense_margin if cfg.radio_steps > 1 else 0.0
    return cfg.obstacles.sensing_radius + SENSE_MARGIN + margin


class RobotController:
    """Robot i's state and its tick. Counts what it lost, substituted and dropped, and the ticks it
    moved farther than the obstacles it was sent cover."""

    def __init__(self, cfg, i: int):
        self.cfg, self.i = cfg, i
        sc = scenario.generate(cfg)
        self.offsets = sc.offsets  # the formation is common knowledge
        self.prm = law.LawParams.from_config(cfg)
        self.rp = receivers.ReceiverParams.from_config(cfg)
        nu, z, w = law.initial_state(cfg, sc.nu0[i : i + 1])
        self.row = law.Row(
            sc.positions[i : i + 1].copy(),
            nu,
            z,
            w,
            np.zeros((1, 2)),
            sc.offsets[i : i + 1].copy(),
            np.zeros((1, law.DRAWS)),
        )
        self.links = np.zeros((1, cfg.robots, receivers.STATE_WIDTH))
        receivers.reset_all(self.rp, self.links)
        self.key = tuple(np.uint64(x) for x in channel.run_key(cfg.seed))
        # reading gradient_noise: the noise goes to this robot's gradient, none to the nu it hears
        eta_sd = float(np.sqrt(cfg.channel.noise_var))
        self.grad_sd = eta_sd if self.prm.gradient_noise > 0.0 else 0.0
        self.noise_sd = 0.0 if self.prm.gradient_noise > 0.0 else eta_sd
        self.radio_counts = np.zeros(node_tick.COUNTS, np.int64)  # lost, substituted, dropped
        self.sensing_exceeded = 0
        self.channel = node_tick.Channel(
            *self.key,
            channel.receiver_word(cfg.channel.scope == "link", i),
            self.noise_sd,
            cfg.channel.noise_var,
        )
        self.reach = cfg.ros.sense_margin if cfg.radio_steps > 1 else np.inf
        self.sense_horizon = sense_horizon(cfg)  # the world's obstacles lie within this

    def draw_reading(self, k: int, compile_only: bool = False) -> None:
        """The readings' draws of tick k (receiver.estimator_input): own, its own nu as the
        failure model corrupts it (the draws its neighbours' copies get, sender scope);
        gradient_noise, the noise on its gradient. ``compile_only``: the warm-up's call, which
        compiles both draws whatever the reading and changes nothing."""
        prm, d, k, i = self.prm, self.row.draws, int(k), int(self.i)
        if prm.own_input > 0.0 or compile_only:
            p_fail = float(self.cfg.channel.p_fail)
            lost, noise = channel.own_corruption(*self.key, k, i, p_fail, self.noise_sd)
            if not compile_only:
                d[0, law.OWN_LOST], d[0, law.OWN_NOISE] = lost, noise
        if prm.gradient_noise > 0.0 or compile_only:
            gx, gy = channel.gradient_noise(*self.key, k, i, self.grad_sd)
            if not compile_only:
                d[0, law.GRAD_X], d[0, law.GRAD_Y] = gx, gy

    @property
    def counts(self) -> dict[str, int]:
        """What it lost, substituted and dropped, and the ticks it moved beyond its sensing."""
        lost, substituted, dropped = (int(x) for x in self.radio_counts)
        return dict(
            lost=lost,
            substituted=substituted,
            dropped=dropped,
            sensing_exceeded=self.sensing_exceeded,
        )

    def step(self, pose, sensed, entries: np.ndarray, substeps: int):
        """``receive`` then ``tick`` in one compiled call (``core.node_tick``): the same
        computation, for the lockstep trigger, which has the inbox and the pose together."""
        self.row.p[0] = pose
        path = np.empty((substeps + 1, 2))
        path[0] = self.row.p[0]
        first = np.zeros(law.OUT_LEN)
        node_tick.robot_tick(
            self.prm,
            self.rp,
            self.channel,
            self.row,
            self.links,
            self.offsets,
            node_tick.EntryViews.of(entries),
            owned(sensed, np.float64),
            substeps,
            first,
            path[1:],
            self.radio_counts,
        )
        self._check_reach(path)
        return first, path

    def _check_reach(self, path: np.ndarray) -> None:
        if len(path) > 1 and np.max(np.hypot(*(path[1:] - path[0]).T)) > self.reach:
            self.sensing_exceeded += 1

    def packet(self) -> tuple[float, np.ndarray, np.ndarray]:
        """(nu, z, w) as this robot broadcasts them now."""
        r = self.row
        return float(r.nu[0]), r.z[0], r.w[0]

    def tick(self, pose, sensed, inbox: law.Inbox, substeps: int):
        """From ``pose`` at the tick (None: where it dead-reckoned itself to): the law's output
        there (OUT_LEN,) and its path, the pose it started from and its position after each of
        ``substeps`` steps (substeps + 1, 2), its state advanced by as many."""
        if pose is not None:
            self.row.p[0] = pose
        start = self.row.p[0].copy()
        out, moves = law.row_tick(self.prm, self.row, inbox, sensed, substeps)
        path = np.vstack([start, moves])
        self._check_reach(path)
        return out, path

    def receive(self, entries: np.ndarray) -> law.Inbox:
        """The receiver policy on what the radio delivered: ``entries (m,)`` of wire.ENTRY (the
        fields of conn_maint_interfaces' InboxEntry), one per neighbour."""
        ch = self.cfg.channel
        senders = np.array(entries["sender"], dtype=np.int64)
        arrived = np.array(entries["arrived"], dtype=np.bool_)
        noise = np.zeros(len(entries))
        rx = channel.receiver_word(ch.scope == "link", self.i)
        for q in np.nonzero(~arrived)[0]:
            # the packet held was sent at step seq (earlier with a delay): its draw is that step's
            seq, j = int(entries["seq"][q]), int(senders[q])
            noise[q] = channel.link_noise(*self.key, seq, j, rx, self.noise_sd)
        used = np.zeros(len(entries))
        usable = np.zeros(len(entries), np.bool_)
        value = np.array(entries["nu"], dtype=np.float64)
        receivers.receive_links(
            self.rp, self.links, senders, arrived, value, noise, ch.noise_var, used, usable
        )
        lost = int(len(arrived) - arrived.sum())
        if lost:
            substituted = int(np.count_nonzero(usable & ~arrived))
            self.radio_counts += (lost, substituted, lost - substituted)
        return law.Inbox(
            p=entries["position"][:, :2],
            z=entries["z"],
            w=entries["w"],
            nu_sent=entries["nu_sent"],
            off=self.offsets[senders],
            nu=used,
            usable=usable,
        )
