"""conn-maint sweep: a Monte Carlo grid over config keys, in parallel, resumable, one CSV row per run."""

from __future__ import annotations

import os
import sys
import time

from . import common

HELP = "run a grid of scenarios x seeds in parallel (local processes or a Dask cluster); resumable CSV"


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
        default=os.cpu_count() or 1,
        help="local worker processes",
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
        f"\rcells {done_cells}/{total_cells} (this run)  {rate:7.1f} runs/s  time left {left:6.0f} s   "
    )
    sys.stderr.flush()


def main(args) -> int:
    from ..studies import sweep

    cfg, _ = common.resolve_config(args)
    if not args.grid:
        raise common.UsageError(
            "--grid: give at least one swept key, e.g. --grid channel.p_fail=0:0.7:0.05"
        )
    if args.executor == "dask" and not args.scheduler:
        raise common.UsageError("--executor dask needs --scheduler ADDRESS")
    try:
        grid = [sweep.parse_grid(g) for g in args.grid]
        allcells = sweep.cells(cfg, grid, args.seeds)
    except (sweep.GridError, ValueError) as exc:
        raise common.UsageError(str(exc)) from None
    common.check_writable(args.out)
    keys = [k for k, _ in grid]
    finished = sweep.done_hashes(args.out) if os.path.exists(args.out) else set()
    todo = sum(c.hash not in finished for c in allcells)
    print(
        f"sweep: {len(allcells)} cells x {args.seeds} seeds; {len(allcells) - todo} already in {args.out}; "
        f"{todo} to run on {args.executor}",
        file=sys.stderr,
    )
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
    except sweep.GridError as exc:
        raise common.UsageError(str(exc)) from None
    except KeyboardInterrupt:
        done = len(sweep.done_hashes(args.out))
        print(
            f"\nsweep: interrupted; {done} of {len(allcells)} cells are in {args.out} (rerun to resume)",
            file=sys.stderr,
        )
        return 130
    if sys.stderr.isatty():
        sys.stderr.write("\n")
    print(
        f"sweep: {len(allcells)} cells done ({runs} runs this time, {time.monotonic() - t0:.1f} s): {args.out}",
        file=sys.stderr,
    )
    if args.summary:
        _write_summary(args.out, keys)
    return 0


def _write_summary(path, keys):
    from ..studies import sweep

    rows, dest = sweep.write_summary(path, keys)
    if not rows:
        return
    cols = keys + [
        "runs",
        "p_disconnect",
        "ci95_lo",
        "ci95_hi",
        "min_lambda2_median",
        "est_err_median",
    ]
    print("  ".join(f"{c:>14}" for c in cols))
    for r in rows:
        print(
            "  ".join(
                f"{r[c]:>14.4g}" if isinstance(r[c], float) else f"{str(r[c]):>14}" for c in cols
            )
        )
    print(f"summary: {dest}", file=sys.stderr)
