"""Robot i's own computation at a radio tick: its receiver policy on its inbox, then M steps of its
law with that inbox held (the functions the batch kernel calls for every robot)."""

from __future__ import annotations

import numpy as np

from ..core import channel, law, receivers, scenario
from ..recording.topics import INBOX_FIELDS

INBOX_FIELD_INDEX = {name: q for q, name in enumerate(INBOX_FIELDS)}
# no neighbour: the senders (m,) and rows (m, len(INBOX_FIELDS)) of an inbox that lists nobody
EMPTY_INBOX = (np.zeros(0, dtype=int), np.zeros((0, len(INBOX_FIELDS))))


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
        )
        self.links = np.zeros((1, cfg.robots, receivers.STATE_WIDTH))
        receivers.reset_all(self.rp, self.links)
        self.key = tuple(np.uint64(x) for x in channel.run_key(cfg.seed))
        self.noise_sd = float(np.sqrt(cfg.channel.noise_var))
        self.counts = dict(lost=0, substituted=0, dropped=0, sensing_exceeded=0)
        self.reach = cfg.ros.sense_margin if cfg.radio_steps > 1 else np.inf
        self.sense_horizon = sense_horizon(cfg)  # the world's obstacles lie within this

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
        if len(moves) and np.max(np.hypot(*(moves - start).T)) > self.reach:
            self.counts["sensing_exceeded"] += 1
        return out, np.vstack([start, moves])

    def receive(self, senders: np.ndarray, rows: np.ndarray) -> law.Inbox:
        """The receiver policy on what the radio delivered: ``rows (m, len(INBOX_FIELDS))`` of
        neighbours ``senders (m,)``."""
        f = INBOX_FIELD_INDEX
        ch = self.cfg.channel
        rx = channel.receiver_word(ch.scope == "link", self.i)
        nu = np.zeros(len(senders))
        usable = np.zeros(len(senders), np.bool_)
        for q, j in enumerate(senders):
            arrived = bool(rows[q, f["arrived"]] > 0.5)
            seq = int(rows[q, f["seq"]])  # the send step of the packet held (earlier with a delay)
            noise = (
                0.0 if arrived else channel.link_noise(*self.key, seq, int(j), rx, self.noise_sd)
            )
            value = float(rows[q, f["nu"]])
            nu[q], usable[q] = receivers.receive(
                self.rp, self.links, 0, int(j), arrived, value, noise, ch.noise_var
            )
            if not arrived:
                self.counts["lost"] += 1
                self.counts["substituted" if usable[q] else "dropped"] += 1
        return law.Inbox(
            p=rows[:, [f["x"], f["y"]]],
            z=rows[:, [f["z1"], f["z2"]]],
            w=rows[:, [f["w1"], f["w2"]]],
            nu_sent=rows[:, f["nu_sent"]],
            off=self.offsets[senders],
            nu=nu,
            usable=usable,
        )
