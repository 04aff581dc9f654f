"""A robot node's lockstep radio tick compiled whole: its receiver policy on each inbox entry as
the radio delivered it, then ``substeps`` steps of its law with that inbox held.

The same compiled pieces as everywhere (``receivers.receive``, ``channel.link_noise``,
``law._row_substeps``), called from one compiled function rather than from Python per
neighbour: a robot's tick in a process that shares two cores with seven others costs several
times what it costs alone, and most of that was the interpreter between the pieces. The entries
are read where the message's bytes hold them (``EntryViews``: the InboxEntry layout of
``recording.wire``), so nothing is copied out of the inbox first.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from . import channel, law, receivers
from .jit import allocating_jit

# InboxEntry, 88 bytes: seq (uint64 word 0), sender (uint32 word 2), arrived (byte 12), then the
# doubles nu, nu_sent, z1, z2, w1, w2, x, y, z (float64 words 2 .. 10)
SEQ, SENDER, ARRIVED = 0, 2, 12
NU, NU_SENT, Z1, W1, X = 2, 3, 4, 6, 8
COUNTS = 3  # lost, substituted, dropped


class EntryViews(NamedTuple):
    """One inbox's entries (m, 88 bytes each) seen as bytes, uint32, uint64 and float64 words."""

    u8: np.ndarray  # (m, 88)
    u32: np.ndarray  # (m, 22)
    u64: np.ndarray  # (m, 11)
    f64: np.ndarray  # (m, 11)

    @classmethod
    def of(cls, entries: np.ndarray) -> EntryViews:
        size = entries.dtype.itemsize
        raw = np.ascontiguousarray(entries).view(np.uint8).reshape(len(entries), size)
        return cls(raw, raw.view(np.uint32), raw.view(np.uint64), raw.view(np.float64))


class Channel(NamedTuple):
    """What a receiver needs of the channel: the run's key, its receiver word and the noise."""

    key0: np.uint64
    key1: np.uint64
    rx_word: int
    noise_sd: float
    noise_var: float


@allocating_jit
def robot_tick(prm, rp, ch, own, links, off_all, e, obst, substeps, first, path, counts):
    """Robot row 0 of ``own`` (``law.Row``) at a radio tick: the receiver policy on the m entries
    ``e`` (``EntryViews``; link states ``links`` (1, N, receivers.STATE_WIDTH), updated), then
    ``substeps`` steps of the law with obstacles ``obst (k, 2)``. The law's output at the tick
    into ``first`` (OUT_LEN,), the positions after each step into ``path (substeps, 2)``; lost,
    substituted and dropped values added to ``counts``."""
    m = e.f64.shape[0]
    width = max(m, 1)
    sender = np.zeros(width, np.int64)
    used = np.zeros((1, width))
    usable = np.zeros((1, width), np.bool_)
    src_p, src_z, src_w = np.zeros((width, 2)), np.zeros((width, 2)), np.zeros((width, 2))
    src_nu, src_off = np.zeros(width), np.zeros((width, 2))
    for q in range(m):
        j = np.int64(e.u32[q, SENDER])
        arrived = e.u8[q, ARRIVED] != 0
        noise = 0.0
        if not arrived:
            seq = np.int64(e.u64[q, SEQ])  # sent at step seq: its draw is that step's
            noise = channel.link_noise(ch.key0, ch.key1, seq, j, ch.rx_word, ch.noise_sd)
        value = e.f64[q, NU]
        used[0, q], usable[0, q] = receivers.receive(
            rp, links, 0, j, arrived, value, noise, ch.noise_var
        )
        if not arrived:
            counts[0] += 1
            counts[1 if usable[0, q] else 2] += 1
        sender[q] = j
        src_nu[q] = e.f64[q, NU_SENT]
        for c in range(2):
            src_z[q, c] = e.f64[q, Z1 + c]
            src_w[q, c] = e.f64[q, W1 + c]
            src_p[q, c] = e.f64[q, X + c]
            src_off[q, c] = off_all[j, c]
    slots = np.arange(width).reshape(1, width)
    nb = law.Neighbours(np.array([m]), slots, slots, np.zeros((1, width)), used, usable)
    src = law.Sources(src_p, src_z, src_w, src_nu, src_off)
    k = obst.shape[0]
    sensed = law.Sensed(obst, np.arange(max(k, 1)).reshape(1, -1), np.array([k]))
    law._row_substeps(prm, substeps, own, nb, src, sensed, np.zeros((1, law.OUT_LEN)), first, path)
