"""conn-maint sweep: a Monte Carlo grid over config keys, in parallel, resumable, one CSV row per
run."""

from __future__ import annotations

import sys
import time

from . import common

HELP = (
    "run a grid of scenarios x seeds in parallel (local processes or a Dask cluster); "
    "resumable CSV"
)


def add_arguments(parser) -> None:
    common.add_scenario_arguments(parser)
    parser.add_argument(
        "--grid",
        action="append",
        default=[],
        metavar="KEY=SPEC",
        help="a swept key: start:stop:step (inclusive) or v1,v2,... (repeatable)",
    )
    parser.add_argument(
        "--seeds", type=common.positive_int, default=100, metavar="K", help="runs per cell"
    )
    parser.add_argument(
        "--out",
        default="sweep.csv",
        metavar="FILE.csv",
        help="results, one row per run (appended; rerunning skips finished cells)",
    )
    parser.add_argument(
        "--workers",
        type=common.positive_int,
        default=1,
        help="local worker processes (1: this process, the kernel's threads on every core)",
    )
    parser.add_argument("--executor", choices=["local", "dask"], default="local")
    parser.add_argument(
        "--scheduler", metavar="ADDRESS", help="Dask scheduler address (with --executor dask)"
    )
    parser.add_argument(
        "--summary",
        action="store_true",
        help="afterwards print the per-cell summary (and write FILE_summary.csv)",
    )


def _progress(done_cells, total_cells, runs, t0):
    if not sys.stderr.isatty():
        return
    el = time.monotonic() - t0
    rate = runs / el if el > 0 else 0.0
    left = (el / done_cells * (total_cells - done_cells)) if done_cells else float("nan")
    sys.stderr.write(
        f"\rcells {done_cells}/{total_cells} (this run)  {rate:7.1f} runs/s  time left "
        f"{left:6.0f} s   "
    )
    sys.stderr.flush()


def _grid(args, cfg):
    from ..studies import sweep

    if not args.grid:
        raise common.UsageError(
            "--grid: give at least one swept key, e.g. --grid channel.p_fail=0:0.7:0.05"
        )
    try:
        grid = [sweep.parse_grid(g) for g in args.grid]
    except (sweep.GridError, ValueError) as exc:
        raise common.UsageError(str(exc)) from None
    keys = [k for k, _ in grid]
    twice = sorted({k for k in keys if keys.count(k) > 1})
    if twice:
        raise common.UsageError(
            f"--grid {twice[0]}: given more than once (give one list of values)"
        )
    try:
        return grid, sweep.cells(cfg, grid, args.seeds)
    except (sweep.GridError, ValueError) as exc:
        raise common.UsageError(str(exc)) from None


def main(args) -> int:
    from ..studies import results, sweep

    cfg, _ = common.resolve_config(args)
    if args.executor == "dask" and not args.scheduler:
        raise common.UsageError("--executor dask needs --scheduler ADDRESS")
    grid, allcells = _grid(args, cfg)
    common.check_writable(args.out)
    keys = [k for k, _ in grid]
    t0 = time.monotonic()
    try:
        runs = sweep.run(
            allcells,
            keys,
            args.out,
            args.workers,
            args.executor,
            args.scheduler,
            on_progress=lambda done, total, runs: _progress(done, total, runs, t0),
        )
    except (sweep.GridError, results.ResultsError) as exc:
        raise common.UsageError(str(exc)) from None
    except KeyboardInterrupt:
        print(
            f"\nsweep: interrupted; the cells finished so far are in {args.out} (rerun the same "
            "command to resume)",
            file=sys.stderr,
        )
        return 130
    if sys.stderr.isatty():
        sys.stderr.write("\n")
    print(
        f"sweep: {len(allcells)} cells done ({runs} runs this time, "
        f"{time.monotonic() - t0:.1f} s): {args.out}",
        file=sys.stderr,
    )
    if args.summary:
        _write_summary(args.out, keys)
    return 0


SUMMARY_COLUMNS = [
    "runs",
    "diverged",
    "p_disconnect",
    "ci95_lo",
    "ci95_hi",
    "min_lambda2_median",
    "est_err_median",
]


def _write_summary(path, keys):
    from ..studies import sweep

    rows, dest = sweep.write_summary(path, keys)
    if not rows:
        return
    cols = keys + SUMMARY_COLUMNS
    print("  ".join(f"{c:>14}" for c in cols))
    for r in rows:
        print("  ".join(_fmt(r[c]) for c in cols))
    print(f"summary: {dest}", file=sys.stderr)


def _fmt(v) -> str:
    if v is None:
        return f"{'-':>14}"
    return f"{v:>14.4g}" if isinstance(v, float) else f"{v!s:>14}"
