"""The up-front work estimate of `sim` (cli/common.work_seconds) against the measured wall time of
the same command, for several shapes of batch, one after the other. Prints a markdown table.

    python bench/work_estimates.py

Each row runs `conn-maint sim --seeds S --json ...` in a fresh process (its ~1.5 s of start-up
included, as a user sees it) after warm-up runs that load the compiled code."""

import argparse
import subprocess
import sys
import time

from conn_maint.cli import common
from conn_maint.core import config

SHAPES = [  # (what, seeds, --set overrides)
    ("N = 5, dt 1e-3, 5 s", 200, {}),
    ("N = 5, dt 1e-3, 50 s", 8, {"duration": 50.0}),
    ("N = 5, dt 1e-3, 400 s", 8, {"duration": 400.0}),
    ("N = 10, dt 1e-3, 200 s", 8, {"robots": 10, "duration": 200.0}),
    ("N = 3, dt 1e-4, 5 s, p_fail 0.3, eta 0.5", 100, {"robots": 3, "dt": 1e-4}),
    ("N = 10, dt 1e-4, 5 s, p_fail 0.3, eta 0.5", 100, {"robots": 10, "dt": 1e-4}),
]
DISTURBED = {"channel.p_fail": 0.3, "channel.noise_var": 0.5}


def sim_argv(seeds: int, overrides: dict) -> list[str]:
    argv = [sys.executable, "-m", "conn_maint.cli.main", "sim", "--seeds", str(seeds), "--json"]
    for key, value in overrides.items():
        argv += ["--set", f"{key}={value}"]
    return argv


def main() -> None:
    argparse.ArgumentParser(description=__doc__.splitlines()[0]).parse_args()
    for warm in ({"duration": 1.0}, {"duration": 1.0, **DISTURBED}):
        subprocess.run(sim_argv(8, warm), check=True, capture_output=True)
    print("| batch | seeds | robot-steps | estimate | measured | estimate/measured |")
    print("|---|---|---|---|---|---|")
    for what, seeds, overrides in SHAPES:
        if "dt" in overrides:
            overrides = {**overrides, **DISTURBED}
        cfg = config.load(None, overrides)
        robot_steps, estimate = common.work_seconds([(seeds, cfg)])
        t0 = time.perf_counter()
        subprocess.run(sim_argv(seeds, overrides), check=True, capture_output=True)
        took = time.perf_counter() - t0
        print(
            f"| {what} | {seeds} | {robot_steps:.3g} | {estimate:.1f} s | {took:.1f} s | "
            f"{estimate / took:.2f} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
