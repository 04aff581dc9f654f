"""The kernel probes of docs/BENCHMARKS.md ("Issue 22, side by side"): run this file with the
Python of each checkout to compare, alternately, in one shell loop. Prints one JSON line.

    python bench/kernel_probes.py            # N = 5, undisturbed and disturbed
    python bench/kernel_probes.py --n100     # N = 100 dense, 100 runs x 500 steps at dt = 1e-4
    python bench/kernel_probes.py --grid     # a sweep-sized batch, N = 3 and 10, one process
"""

import argparse
import json

import numba

from conn_maint.cli import bench
from conn_maint.core import config


def measure(cfg, runs: int, threads: int) -> dict:
    """CPU nanoseconds per robot-step and robot-steps per wall second (``bench._time_batch``)."""
    rate, cpu_ns = bench._time_batch(cfg, runs, threads)
    return dict(cpu_ns=round(cpu_ns, 1), wall_rate=round(rate))


def n5() -> dict:
    out = {}
    for name, sets in (("clean", {}), ("disturbed", bench.DISTURBED)):
        cfg = config.load(None, {"robots": 5, "duration": 1.0, **sets})
        one, two = measure(cfg, 256, 1), measure(cfg, 256, 2)
        out[name] = dict(
            cpu_ns_1t=one["cpu_ns"], rate_1t=one["wall_rate"], rate_2t=two["wall_rate"]
        )
    return out


def n100() -> dict:
    cfg = config.load(None, {"robots": 100, "dt": 1e-4, "duration": 0.05})
    return dict(n100_rate_2t=measure(cfg, 100, numba.config.NUMBA_NUM_THREADS)["wall_rate"])


def grid() -> dict:
    return {f"grid_n{n}": round(bench._grid_probe((n, 50, 5000))[1]) for n in (3, 10)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n100", action="store_true")
    parser.add_argument("--grid", action="store_true")
    args = parser.parse_args()
    print(json.dumps(n100() if args.n100 else grid() if args.grid else n5()))


if __name__ == "__main__":
    main()
