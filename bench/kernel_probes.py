"""The kernel probes of docs/BENCHMARKS.md ("Issue 22, side by side"): run this file with the
Python of each checkout to compare, alternately, in one shell loop. Prints one JSON line.

    python bench/kernel_probes.py            # N = 5, undisturbed and disturbed
    python bench/kernel_probes.py --n100     # N = 100 dense, 100 runs x 500 steps at dt = 1e-4
    python bench/kernel_probes.py --grid     # a sweep-sized batch, N = 3 and 10, one process
"""

import argparse
import json
import time

import numba

from conn_maint.cli import bench
from conn_maint.core import config
from conn_maint.sim import batch

DISTURBED = {"channel.p_fail": 0.3, "channel.noise_var": 0.5}


def measure(cfg, runs: int, threads: int) -> dict:
    """CPU nanoseconds per robot-step and robot-steps per wall second of ``runs`` runs."""
    numba.set_num_threads(threads)
    batch.simulate(cfg.replace(duration=2 * cfg.dt), range(2))  # compiled code loaded
    wall, cpu = time.perf_counter(), time.process_time()
    batch.simulate(cfg, range(runs))
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    robot_steps = runs * cfg.robots * cfg.steps
    return dict(cpu_ns=round(1e9 * cpu / robot_steps, 1), wall_rate=round(robot_steps / wall))


def n5() -> dict:
    out = {}
    for name, sets in (("clean", {}), ("disturbed", DISTURBED)):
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
