"""Where a robot-step of the batch kernel goes: its observers taken away one at a time (issue 31,
round 4, docs/BENCHMARKS.md).

The lambda2 monitor (with the deflated Laplacian it reads), the spectrum of u^c and the running
statistics only observe a run: without them the team moves exactly as with them, so what each
costs is the difference. Each case runs in a fresh process whose kernel is compiled with those
helpers replaced by ones that do nothing (into a temporary numba cache, so no other run sees
them). Then, as ``kernel_probes.py --parts``: 60 whole 5 s missions at dt = 1e-4, N = 5, one
thread, a grid cell (p_fail 0.3, eta 0.5) and undisturbed. Prints one JSON line, CPU ns per
robot-step.

    python bench/ablate_probe.py
"""

import json
import os
import subprocess
import sys
import tempfile

CASES = {
    "whole": [],
    "no_monitor": ["monitor"],
    "no_spectrum": ["spectrum"],
    "no_statistics": ["statistics"],
    "no_observers": ["monitor", "spectrum", "statistics"],
}

CHILD = """
import json, math, sys, types
from conn_maint.cli import bench
from conn_maint.core import config, spectrum
import numba

inline_jit = numba.njit(inline='always')  # uncached: defined here, not in a file
from conn_maint.sim import kernel

off = sys.argv[1:]


@inline_jit
def no_monitor(k, b, dt, exact, mon):
    return math.nan


@inline_jit
def nothing3(a, b, c):
    pass


@inline_jit
def nothing4(a, b, c, d):
    pass


@inline_jit
def nothing6(a, b, c, d, e, f):
    pass


if "monitor" in off:
    kernel._monitor_step = no_monitor
    stand_in = types.ModuleType("spectrum_without_monitor")
    stand_in.weight_matrix = spectrum.weight_matrix
    stand_in.smallest_eigenpair = spectrum.smallest_eigenpair
    stand_in.deflated_laplacian = nothing3
    kernel.spectrum = stand_in
if "spectrum" in off:
    kernel._spectrum_add = nothing4
    kernel._spectrum_flush = nothing3
if "statistics" in off:
    kernel._estimate_stats = nothing6
out = {}
for name, sets in (("grid_cell", bench.DISTURBED), ("undisturbed", {})):
    cfg = config.load(None, {"robots": 5, "dt": 1e-4, "duration": 5.0, **sets})
    out[name] = round(bench._time_batch(cfg, 60, 1)[1], 1)
print(json.dumps(out))
"""


def main() -> None:
    out = {}
    for name, off in CASES.items():
        with tempfile.TemporaryDirectory() as cache:
            env = dict(os.environ, NUMBA_CACHE_DIR=cache)
            run = subprocess.run(
                [sys.executable, "-c", CHILD, *off], env=env, capture_output=True, text=True
            )
        if run.returncode != 0:
            sys.exit(f"{name}: {run.stderr[-3000:]}")
        out[name] = json.loads(run.stdout.splitlines()[-1])
    print(json.dumps(out))


if __name__ == "__main__":
    main()
