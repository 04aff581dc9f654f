"""The kernel probes of docs/BENCHMARKS.md ("side by side" sections): run this file with each
checkout on the path (``PYTHONPATH=<checkout>``), alternately, in one shell loop. Prints one JSON
line.

    python bench/kernel_probes.py            # N = 5, undisturbed and disturbed
    python bench/kernel_probes.py --n100     # N = 100 dense, 100 runs x 500 steps at dt = 1e-4
    python bench/kernel_probes.py --grid     # a sweep-sized batch, N = 3 and 10, one process
    python bench/kernel_probes.py --paper-dt # the grid's shape at dt = 1e-4: whole 5 s missions
    python bench/kernel_probes.py --parts    # at dt = 1e-4, what the obstacles and the radio cost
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


PARTS = {  # at dt = 1e-4, N = 5, whole 5 s missions: a grid cell, then one thing taken away
    "disturbed": bench.DISTURBED,
    "disturbed_no_obstacles": {**bench.DISTURBED, "obstacles.count": 0},
    "disturbed_radio_1ms": {**bench.DISTURBED, "radio.period": 1e-3},
    "clean": {},
    "clean_no_obstacles": {"obstacles.count": 0},
}


def parts() -> dict:
    """CPU ns per robot-step on one thread of 60 runs, each case twice, alternately."""
    cases = {
        name: config.load(None, {"robots": 5, "dt": 1e-4, "duration": 5.0, **sets})
        for name, sets in PARTS.items()
    }
    out = {name: [] for name in cases}
    for _ in range(2):
        for name, cfg in cases.items():
            out[name].append(measure(cfg, 60, 1)["cpu_ns"])
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n100", action="store_true")
    parser.add_argument("--grid", action="store_true")
    parser.add_argument("--paper-dt", action="store_true")
    parser.add_argument("--parts", action="store_true")
    args = parser.parse_args()
    chosen = {"n100": n100, "grid": grid, "paper_dt": paper_dt, "parts": parts}
    probe = next((fn for flag, fn in chosen.items() if getattr(args, flag)), n5)
    print(json.dumps(probe()))


if __name__ == "__main__":
    main()
