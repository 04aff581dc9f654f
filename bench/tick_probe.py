"""What one radio tick of the batch kernel costs, and its parts (issue 31, round 4: the disturbed
radio at the paper's dt, docs/BENCHMARKS.md). Run it with each checkout on the path
(``PYTHONPATH=<checkout>``), alternately, in one shell loop.

A team of N = 5 in range of one another (every weight 0.5), p_fail 0.3 and eta 0.5 unless
``clean``, one thread, many ticks in one compiled loop: the kernel's whole tick
(``kernel._radio_tick``: the packets, the radio, each receiver's policy), the radio alone
(``channel.fill_packets`` and ``channel.radio_tick``), and the N draws of a tick alone (one per
sender, as scope sender reads them). Prints one JSON line, ns per tick.

    python bench/tick_probe.py [--ticks 300000]
"""

import argparse
import json
import time

import numba
import numpy as np

from conn_maint.cli import bench
from conn_maint.core import channel, config, receivers
from conn_maint.sim import batch, kernel

WHOLE_TICK, RADIO_ALONE, DRAWS_ALONE = 0, 1, 2


@numba.njit
def ticks_loop(ticks, a, rp, chp, radio, team, links, sensing, part):
    own, nb, _, _ = kernel._law_views(0, True, team, links, radio, sensing)
    run = kernel._radio_run(radio, 0, False)
    scratch = kernel._radio_scratch(a.shape[0])
    key0, key1, p_fail, noise_sd = run[0], run[1], run[2], run[3]
    packets, listed, arrived, seq, value, noise, cache = scratch
    acc = 0.0
    for k in range(ticks):
        if part == WHOLE_TICK:
            kernel._radio_tick(k, 1, a, rp, chp, run, True, own, nb, links.state[0], scratch)
        elif part == RADIO_ALONE:
            channel.fill_packets(own.nu, own.z, own.w, own.p, packets)
            channel.radio_tick(
                chp,
                key0,
                key1,
                k,
                1,
                p_fail,
                noise_sd,
                packets,
                a,
                False,
                (run[5], run[6], run[7], run[8]),
                (listed, arrived, seq, value, noise),
                cache,
            )
        else:
            for j in range(a.shape[0]):
                u, g, _ = channel.link_draws(key0, key1, k, j, channel.SENDER_SCOPE)
                acc += u + g
        acc += nb.nu[0, 0] + value[1, 0]
    return acc


def ns_per_tick(sets: dict, part: int, ticks: int) -> float:
    cfg = config.load(None, {"robots": 5, "duration": 0.01, **sets})
    seeds = np.arange(1)
    scen = [batch.scenario.generate(cfg, 0)]
    pf, nv = batch._channel_per_run(cfg, 1, None, None)
    radio, team, links, sensing, *_ = batch._initial_state(cfg, seeds, scen, pf, nv, [], 10)
    rp = receivers.ReceiverParams.from_config(cfg)
    chp = channel.ChannelParams.from_config(cfg)
    a = np.full((5, 5), 0.5)
    np.fill_diagonal(a, 0.0)
    ticks_loop(2, a, rp, chp, radio, team, links, sensing, part)  # compiled before timing
    radio.last[:] = -1
    t = time.process_time()
    ticks_loop(ticks, a, rp, chp, radio, team, links, sensing, part)
    return round((time.process_time() - t) / ticks * 1e9, 1)


CASES = {
    "tick_disturbed": (bench.DISTURBED, WHOLE_TICK),
    "radio_alone": (bench.DISTURBED, RADIO_ALONE),
    "draws_alone": (bench.DISTURBED, DRAWS_ALONE),
    "tick_clean": ({}, WHOLE_TICK),
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=int, default=300_000)
    args = parser.parse_args()
    numba.set_num_threads(1)
    out = {}
    for _ in range(2):  # each case twice, alternately: this machine's noise
        for name, (sets, part) in CASES.items():
            out.setdefault(name, []).append(ns_per_tick(sets, part, args.ticks))
    print(json.dumps(out))


if __name__ == "__main__":
    main()
