"""conn-maint sweep: a Monte Carlo grid over config keys, in parallel, resumable, one CSV row per
run."""

from __future__ import annotations

import math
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
    parser.add_argument(
        "--executor",
        choices=["local", "dask"],
        default="local",
        help="where the batches run: local processes, or an existing Dask cluster (--scheduler)",
    )
    parser.add_argument(
        "--scheduler", metavar="ADDRESS", help="Dask scheduler address (with --executor dask)"
    )
    parser.add_argument(
        "--summary",
        action="store_true",
        help="afterwards print the per-cell summary (and write FILE_summary.csv)",
    )
    common.add_allow_large(parser)


class _Progress:
    """Cells done, runs/s and time left: one updating line on a terminal, else a line every
    common.PROGRESS_EVERY_S (a sweep in a log is never silent for long)."""

    def __init__(self):
        self.t0 = self.last = time.monotonic()
        self.tty = sys.stderr.isatty()

    def __call__(self, done_cells, total_cells, runs):
        now = time.monotonic()
        el = now - self.t0
        rate = runs / el if el > 0 else 0.0
        left = (el / done_cells * (total_cells - done_cells)) if done_cells else float("nan")
        text = (
            f"cells {done_cells}/{total_cells} (this run)  {rate:7.1f} runs/s  time left "
            f"{left:6.0f} s"
        )
        if self.tty:
            sys.stderr.write(f"\r{text}   ")
        elif now - self.last >= common.PROGRESS_EVERY_S and done_cells < total_cells:
            self.last = now
            sys.stderr.write(f"sweep: {text}\n")
        sys.stderr.flush()


MAX_CELLS = 100_000  # a larger grid is asked for with --allow-large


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
    if "seed" in keys:
        raise common.UsageError(
            "--grid seed=...: the seeds are not a grid key (each cell runs --seeds K seeds from "
            "--seed S); give --seed and --seeds"
        )
    twice = sorted({k for k in keys if keys.count(k) > 1})
    if twice:
        raise common.UsageError(
            f"--grid {twice[0]}: given more than once (give one list of values)"
        )
    size = math.prod(len(v) for _, v in grid)
    if size > MAX_CELLS and not args.allow_large:
        raise common.UsageError(
            f"--grid: {size} cells x {args.seeds} seeds ({size * args.seeds:.3g} runs), more "
            f"than the {MAX_CELLS} cells a sweep runs unasked: pass --allow-large to run it"
        )
    if size > 10_000:  # building them takes a while: say so first
        print(f"sweep: building {size} cells x {args.seeds} seeds", file=sys.stderr, flush=True)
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
    common.check_writable(args.out, "a results table (appended, and repaired by a rename)")
    # a batch holds up to sweep.TASK_RUNS runs (at least one cell): the costliest cell's batch
    from ..sim import batch

    costliest = max(allcells, key=lambda c: batch.memory_bytes(c.cfg, 1)).cfg
    runs = max(args.seeds, sweep.TASK_RUNS // args.seeds * args.seeds)
    common.check_memory(costliest, runs, allow_large=args.allow_large)
    common.check_work("sweep", [(c.seeds, c.cfg) for c in allcells], allow_large=args.allow_large)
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
            on_progress=_Progress(),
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
