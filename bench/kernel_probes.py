"""The kernel probes of docs/BENCHMARKS.md ("side by side" sections): run this file with each
checkout on the path (``PYTHONPATH=<checkout>``), alternately, in one shell loop. Prints one JSON
line.

    python bench/kernel_probes.py            # N = 5, undisturbed and disturbed
    python bench/kernel_probes.py --n100     # N = 100 dense, 100 runs x 500 steps at dt = 1e-4
    python bench/kernel_probes.py --grid     # a sweep-sized batch, N = 3 and 10, one process
    python bench/kernel_probes.py --paper-dt # the grid's shape at dt = 1e-4: whole 5 s missions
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


def paper_dt() -> dict:
    """Six eta cells x 10 seeds at p_fail 0.3, whole 5 s missions at dt = 1e-4, N = 5 and 10."""
    probe = {n: bench._grid_probe((n, 10, 50_000, {"dt": 1e-4}))[1] for n in (5, 10)}
    return {f"paper_dt_n{n}": round(rate) for n, rate in probe.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n100", action="store_true")
    parser.add_argument("--grid", action="store_true")
    parser.add_argument("--paper-dt", action="store_true")
    args = parser.parse_args()
    probe = n100 if args.n100 else grid if args.grid else paper_dt if args.paper_dt else n5
    print(json.dumps(probe()))


if __name__ == "__main__":
    main()
