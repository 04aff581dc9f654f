"""Issue 31's next lever, sized before it is built: the N senders' Philox blocks of a tick in SIMD
lanes. A grid cell's radio (scope sender) draws one block per sender and tick, and turns two of
its words into a normal by Box-Muller (``core.channel.link_draws``). This times, on one thread,
per draw:

- ``per_sender``: ``link_draws`` sender after sender, as ``channel.sender_tick`` does;
- ``rows_blocks_only``: ``channel.philox4x32``'s rounds, inlined at numba's level (as a call, its
  status check keeps LLVM from vectorising the loop), for the N senders in one loop, the words
  into an (N, 4) array (a sender's four words together), no normals;
- ``lanes_blocks_only``: the same into a (4, N) array (each word across the senders), which LLVM
  vectorises: AVX2's ``vpmuludq`` makes four senders' products at once (``--asm`` counts them);
- ``lanes_then_normals``: those blocks, then Box-Muller over them: a draw as a tick could make it.

The draws are the same values in every variant (checked). Prints one JSON line, ns per draw.

    python bench/sender_lanes_probe.py [--robots 5 10] [--ticks 400000] [--asm]
"""

import argparse
import json
import math
import re
import time

import numba
import numpy as np

from conn_maint.core import channel

KEY0, KEY1 = 0x1234567, 0x89ABCDE
SCOPE = channel.SENDER_SCOPE
LOW = np.uint64(0xFFFFFFFF)
HIGH = np.uint64(32)
TWO_M32 = 2.0**-32
philox = numba.njit(inline="always", error_model="numpy")(channel.philox4x32.py_func)


@numba.njit(error_model="numpy")
def per_sender(ticks, n, out):
    for s in range(ticks):
        for j in range(n):
            u, g, _ = channel.link_draws(KEY0, KEY1, s, j, SCOPE)
            out[j] = u + g
    return out


@numba.njit(error_model="numpy")
def _rows(s, n, words):
    su = np.uint64(s)
    for j in range(n):
        w0, w1, w2, w3 = philox(su & LOW, su >> HIGH, j, SCOPE, KEY0, KEY1)
        words[j, 0] = w0
        words[j, 1] = w1
        words[j, 2] = w2
        words[j, 3] = w3


@numba.njit(error_model="numpy")
def _lanes(s, n, words):
    su = np.uint64(s)
    for j in range(n):
        w0, w1, w2, w3 = philox(su & LOW, su >> HIGH, j, SCOPE, KEY0, KEY1)
        words[0, j] = w0
        words[1, j] = w1
        words[2, j] = w2
        words[3, j] = w3


@numba.njit(error_model="numpy")
def rows_blocks_only(ticks, n, words):
    acc = np.uint64(0)
    for s in range(ticks):
        _rows(s, n, words)
        acc ^= words[n - 1, 3]
    return acc


@numba.njit(error_model="numpy")
def lanes_blocks_only(ticks, n, words):
    acc = np.uint64(0)
    for s in range(ticks):
        _lanes(s, n, words)
        acc ^= words[3, n - 1]
    return acc


@numba.njit(error_model="numpy")
def lanes_then_normals(ticks, n, words, out):
    for s in range(ticks):
        _lanes(s, n, words)
        for j in range(n):
            u_a = (np.float64(words[1, j]) + 0.5) * TWO_M32
            normal = math.sqrt(-2.0 * math.log(u_a)) * math.cos(
                2.0 * math.pi * (np.float64(words[2, j]) * TWO_M32)
            )
            out[j] = np.float64(words[0, j]) * TWO_M32 + normal
    return out


def ns_per_draw(call, ticks: int, n: int) -> float:
    call(2)  # compiled before timing
    t = time.process_time()
    call(ticks)
    return round((time.process_time() - t) / (ticks * n) * 1e9, 1)


def measure(n: int, ticks: int) -> dict:
    rows = np.zeros((n, 4), dtype=np.uint64)
    lanes = np.zeros((4, n), dtype=np.uint64)
    a, b = np.zeros(n), np.zeros(n)
    assert np.array_equal(per_sender(7, n, a), lanes_then_normals(7, n, lanes, b))
    rows_blocks_only(7, n, rows)
    assert np.array_equal(rows.T, lanes)  # tick 6's blocks, both layouts
    calls = {
        "per_sender_ns": lambda t: per_sender(t, n, a),
        "rows_blocks_only_ns": lambda t: rows_blocks_only(t, n, rows),
        "lanes_blocks_only_ns": lambda t: lanes_blocks_only(t, n, lanes),
        "lanes_then_normals_ns": lambda t: lanes_then_normals(t, n, lanes, b),
    }
    out: dict = {}
    for _ in range(3):  # alternately: this machine's noise
        for name, call in calls.items():
            out.setdefault(name, []).append(ns_per_draw(call, ticks, n))
    return out


def simd_multiplies(fn) -> dict:
    """Scalar and AVX2 64-bit products in ``fn``'s compiled code."""
    asm = "".join(fn.inspect_asm().values())
    return dict(imul=len(re.findall(r"\bimul", asm)), vpmuludq=asm.count("vpmuludq"))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", type=int, nargs="+", default=[5, 10])
    parser.add_argument("--ticks", type=int, default=400_000)
    parser.add_argument("--asm", action="store_true", help="also count the products' kinds")
    args = parser.parse_args()
    numba.set_num_threads(1)
    out: dict = {f"N={n}": measure(n, args.ticks) for n in args.robots}
    if args.asm:
        kinds = (rows_blocks_only, lanes_blocks_only)
        out["asm"] = {f.__name__: simd_multiplies(f) for f in kinds}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
