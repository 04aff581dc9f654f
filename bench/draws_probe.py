"""What a link's random draws cost on a disturbed radio tick (issue 31: the radio at every step of
the paper's dt is about 38 % of a disturbed robot-step, docs/BENCHMARKS.md).

Per link and tick the radio reads one Philox4x32-10 block and, with noise, turns two of its words
into a normal by Box-Muller (``core.channel.link_draws``). This times, on one thread, every link of
a team of N robots over many ticks: the whole ``link_draws``, and ``philox4x32`` alone (the
difference is Box-Muller's log, sqrt and cos and the conversions). Prints one JSON line, ns per
link.

    python bench/draws_probe.py [--robots 5] [--ticks 200000]
"""

import argparse
import json
import time

import numba
import numpy as np

from conn_maint.core import channel

KEY0, KEY1 = 0x1234567, 0x89ABCDE


@numba.njit(error_model="numpy")
def whole_draws(ticks, n):
    acc = 0.0
    for s in range(ticks):
        for j in range(n):
            for i in range(n):
                if i != j:
                    u, g, _ = channel.link_draws(KEY0, KEY1, s, j, i)
                    acc += u + g
    return acc


@numba.njit(error_model="numpy")
def blocks_alone(ticks, n):
    acc = np.uint64(0)
    for s in range(ticks):
        su = np.uint64(s)
        for j in range(n):
            for i in range(n):
                if i != j:
                    w0, w1, w2, w3 = channel.philox4x32(
                        su & np.uint64(0xFFFFFFFF), su >> np.uint64(32), j, i, KEY0, KEY1
                    )
                    acc ^= w0 ^ w1 ^ w2 ^ w3
    return acc


def ns_per_link(fn, ticks: int, n: int) -> float:
    fn(2, n)  # compiled before timing
    t = time.process_time()
    fn(ticks, n)
    return round((time.process_time() - t) / (ticks * n * (n - 1)) * 1e9, 1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", type=int, default=5)
    parser.add_argument("--ticks", type=int, default=200_000)
    args = parser.parse_args()
    numba.set_num_threads(1)
    out = {"robots": args.robots, "ticks": args.ticks}
    for _ in range(2):  # alternately, twice: this machine's noise
        for name, fn in (("link_draws_ns", whole_draws), ("philox_block_ns", blocks_alone)):
            out.setdefault(name, []).append(ns_per_link(fn, args.ticks, args.robots))
    print(json.dumps(out))


if __name__ == "__main__":
    main()
