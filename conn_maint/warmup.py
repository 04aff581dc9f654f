"""Compile every compiled function of the package once, into numba's on-disk cache.

``make setup`` runs ``python -m conn_maint.warmup`` so that the first simulation or mission pays no
compilation (about a minute on this 2-core machine, once per source change); the nodes also call
the part they use before they announce themselves ready (``warm_up_robot`` etc.), so a mission
never waits on a compiler. The calls use the argument types of the real callers: numba compiles one
version per combination of types, so a warm-up with other types would not help.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from .core import channel, config, graph, law, receivers


def warm_up_robot(cfg) -> None:
    """The robot node's path: its receiver policy on a lost and an arrived value, then its law."""
    prm = law.LawParams.from_config(cfg)
    rp = receivers.ReceiverParams.from_config(cfg)
    states = np.zeros((1, cfg.robots, receivers.STATE_WIDTH))
    receivers.reset_all(rp, states)
    key = tuple(np.uint64(x) for x in channel.run_key(0))
    rx = channel.receiver_word(cfg.channel.scope == "link", 0)
    noise = channel.link_noise(*key, 0, 1, rx, 0.5)
    for arrived in (np.True_, np.False_):
        receivers.receive(rp, states, 0, 1, arrived, np.float64(0.1), noise, 0.25)
    row = law.Row(
        np.zeros((1, 2)),
        np.zeros(1),
        np.array([[0.0, 0.8]]),
        np.zeros((1, 2)),
        np.zeros((1, 2)),
        np.zeros((1, 2)),
    )
    inbox = law.Inbox(
        p=np.ones((1, 2)),
        z=np.zeros((1, 2)),
        w=np.zeros((1, 2)),
        off=np.zeros((1, 2)),
        nu_sent=np.zeros(1),
        nu=np.zeros(1),
        usable=np.ones(1, np.bool_),
    )
    out = law.row_law(prm, row, inbox, np.ones((1, 2)))
    law.euler_step(0, row.p, row.nu, row.z, row.w, row.uf, out[None], cfg.dt)


def warm_up_relay(cfg) -> None:
    """The relay's radio: one delivery between two robots."""
    chp = channel.ChannelParams.from_config(cfg)
    n = 2
    channel.deliver(
        chp,
        channel.run_key(0),
        0,
        cfg.radio_steps,
        0.1,
        0.5,
        np.zeros((n, channel.PACKET)),
        np.ones((n, n)) - np.eye(n),
        channel.radio_state(n, chp),
    )


def warm_up_world(cfg) -> None:
    """The world's sensing of obstacles and the weights every node computes."""
    cand = np.zeros((1, 1), np.int64)
    law.sense_obstacles(np.float64(0.0), np.float64(0.0), np.ones((1, 2)), 1.0, cand, 0)
    graph.weights(np.zeros((2, 2)), cfg.radio.range, cfg.sigma2)


def warm_up_batch(cfg) -> None:
    from .sim import batch

    batch.simulate(cfg.replace(**{"duration": 10 * cfg.dt}), [0, 1], record_runs=[0])


def main() -> int:
    t0 = time.monotonic()
    cfg = config.Config()
    for part in (warm_up_world, warm_up_relay, warm_up_robot, warm_up_batch):
        part(cfg)
    print(f"conn_maint: compiled functions ready ({time.monotonic() - t0:.1f} s)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
