"""conn-maint sim: run the batch simulator for K seeds and print or record the result."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from .. import files
from . import common

HELP = "run the batch simulator (compiled kernel, runs in parallel)"
EXIT_DIVERGED = 3  # a run's state went non-finite: no result for it (the others are reported)


def add_arguments(parser) -> None:
    common.add_scenario_arguments(parser)
    parser.add_argument(
        "--seeds",
        type=common.positive_int,
        default=1,
        metavar="K",
        help="number of runs, seeds seed, seed+1, ..., seed+K-1",
    )
    parser.add_argument(
        "--out",
        metavar="FILE.mcap",
        help="record the run as a ROS 2 MCAP bag (with K > 1: FILE_seed<S>.mcap per seed)",
    )
    parser.add_argument(
        "--record-every",
        type=common.positive_int,
        default=None,
        metavar="M",
        help="record every M-th step (default: about 100 Hz, i.e. round(0.01/dt))",
    )
    parser.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    parser.add_argument(
        "--summary-out", metavar="FILE.json", help="also write the JSON summary to a file"
    )
    common.add_rosbag2(parser)
    common.add_allow_large(parser)


RECORDING = "a recording (it is written under <name>.partial and renamed into place)"


def _out_paths(out: str, seeds) -> list[Path]:
    p = Path(out)
    if len(seeds) == 1:
        return [p]
    return [p.with_name(f"{p.stem}_seed{s}{p.suffix or '.mcap'}") for s in seeds]


def main(args) -> int:

    cfg, scenario_text = common.resolve_config(args)
    seeds = [cfg.seed + i for i in range(args.seeds)]
    if args.out == "":
        raise common.UsageError(
            "--out '': give a file name (or leave --out out to record nothing)"
        )
    outs = _out_paths(args.out, seeds) if args.out else []
    folders = []
    try:
        if args.rosbag2:
            for i, p in enumerate(outs):
                folder, outs[i] = common.make_bag_folder(str(p))
                folders.append(folder)
        return _check_and_run(args, cfg, scenario_text, seeds, outs)
    except common.UsageError:
        for folder in folders:
            common.remove_if_empty(folder)
        raise


def _check_and_run(args, cfg, scenario_text, seeds, outs) -> int:
    from ..recording import topics
    from ..sim import batch

    every = args.record_every or max(1, int(round(0.01 / cfg.dt)))
    samples = len(batch.record_steps(cfg.steps, every))
    for p in outs:
        common.check_space(
            common.check_writable(str(p), RECORDING), topics.sim_record_bytes(cfg.robots, samples)
        )
        common.check_no_partial(p)
    if args.summary_out:
        common.check_writable(args.summary_out)
    named = {}
    for seed, p in zip(seeds, outs, strict=False):  # no --out: no recordings
        named[f"--out (seed {seed})"] = p
        named[f"--out (seed {seed}) while it grows"] = files.partial_path(p)
    common.check_distinct({**named, "--summary-out": args.summary_out})
    common.check_memory(
        cfg, len(seeds), recorded=len(outs), samples=samples, allow_large=args.allow_large
    )
    common.check_work("sim", [(len(seeds), cfg)], allow_large=args.allow_large)
    with common.lock_outputs(
        {**{f"--out {p}": p for p in outs}, "--summary-out": args.summary_out}
    ):
        return _simulate_and_write(args, cfg, scenario_text, seeds, outs, every)


def _simulate_and_write(args, cfg, scenario_text, seeds, outs, every) -> int:
    from ..recording import rosbag2, sim_record
    from ..sim import batch

    result = batch.simulate(
        cfg,
        seeds,
        record_runs=range(len(seeds)) if outs else (),
        record_every=every,
        progress=common.progress_printer(f"sim {len(seeds)} run(s)"),
    )
    summary = result.summary()
    summary["config"] = cfg.to_dict()
    report_divergence(summary)
    try:
        for i, p in enumerate(outs):
            counts = sim_record.write_run(p, result, i, scenario_text)
            record = dict(seed=seeds[i], path=str(p), messages=sum(counts.values()))
            if args.rosbag2:
                record["bag"] = str(rosbag2.write_metadata(p))
            summary.setdefault("records", []).append(record)
        text = json.dumps(summary, indent=None if args.json else 2)
        if args.summary_out:
            files.write_text(args.summary_out, json.dumps(summary, indent=2) + "\n")
    except OSError as exc:
        raise common.UsageError(
            f"writing the results: {exc.strerror or exc} ({exc.filename}); "
            "nothing was left under a final name half written"
        ) from None
    if args.json:
        print(text)
    else:
        _print_table(summary)
    return EXIT_DIVERGED if summary["p_disconnect"]["diverged"] else 0


def _cell(x, fmt="{:.3f}"):
    return "-" if x is None else fmt.format(x)


def _print_table(summary) -> None:
    print(
        f"{'seed':>6} {'connected':>9} {'min_l2':>8} {'t_disc':>7} {'l2_end':>7} {'est_end':>7} "
        f"{'form_err':>8} {'hf>10Hz':>7}"
    )
    for r in summary["runs"]:
        status = "diverged" if r["diverged"] else str(r["connected"])
        metrics = [r["min_lambda2"], r["t_disconnect"], r["lambda2_final"], r["estimate_final"]]
        row = " ".join(f"{_cell(x):>7}" for x in metrics)
        print(
            f"{r['seed']:>6} {status:>9} {row} {_cell(r['formation_error_final']):>8} "
            f"{_cell(r['hf_power_ratio']):>7}"
        )
    print(p_disconnect_line(summary["p_disconnect"]))
    for rec in summary.get("records", []):
        print(f"recorded seed {rec['seed']}: {rec['path']} ({rec['messages']} messages)")
    sys.stdout.flush()


def p_disconnect_line(pd: dict) -> str:
    """P(disconnect) with its interval and counts, and the diverged runs left out of it."""
    diverged = f"; {pd['diverged']} diverged, left out" if pd["diverged"] else ""
    if pd["estimate"] is None:
        return f"P(disconnect) undefined: no run with a finite state{diverged}"
    lo, hi = pd["ci95"]
    return (
        f"P(disconnect) = {pd['estimate']:.3f}  95% CI [{lo:.3f}, {hi:.3f}]  "
        f"({pd['disconnected']}/{pd['runs']} runs{diverged})"
    )


def report_divergence(summary: dict, verb: str = "sim") -> None:
    """One stderr line naming the runs whose state went non-finite (they are not results)."""
    bad = [r for r in summary["runs"] if r["diverged"]]
    if bad:
        seeds = ", ".join(str(r["seed"]) for r in bad[:10]) + (" ..." if len(bad) > 10 else "")
        first = min(r["t_diverged"] for r in bad)
        print(
            f"{verb}: {len(bad)} run(s) diverged (state not finite, first at t = {first:.4f} s; "
            f"seeds {seeds}): counted apart, not as disconnections",
            file=sys.stderr,
        )
