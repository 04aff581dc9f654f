"""conn-maint sim: run the batch simulator for K seeds and print or record the result."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from . import common

HELP = "run the vectorised batch simulator"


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


def _out_paths(out: str, seeds) -> list[Path]:
    p = Path(out)
    if len(seeds) == 1:
        return [p]
    return [p.with_name(f"{p.stem}_seed{s}{p.suffix or '.mcap'}") for s in seeds]


def main(args) -> int:
    from ..recording import sim_record
    from ..sim import batch

    cfg, scenario_text = common.resolve_config(args)
    seeds = [cfg.seed + i for i in range(args.seeds)]
    outs = _out_paths(args.out, seeds) if args.out else []
    for p in outs:
        common.check_writable(str(p))
    if args.summary_out:
        common.check_writable(args.summary_out)
    every = args.record_every or max(1, int(round(0.01 / cfg.dt)))
    result = batch.simulate(
        cfg,
        seeds,
        record_runs=range(len(seeds)) if outs else (),
        record_every=every,
        progress=common.progress_printer(f"sim {len(seeds)} run(s)"),
    )
    summary = result.summary()
    summary["config"] = cfg.to_dict()
    for i, p in enumerate(outs):
        counts = sim_record.write_run(p, result, i, scenario_text)
        summary.setdefault("records", []).append(
            dict(seed=seeds[i], path=str(p), messages=sum(counts.values()))
        )
    text = json.dumps(summary, indent=None if args.json else 2)
    if args.summary_out:
        Path(args.summary_out).write_text(json.dumps(summary, indent=2) + "\n")
    if args.json:
        print(text)
    else:
        _print_table(summary)
    return 0


def _print_table(summary) -> None:
    def f(x, fmt="{:.3f}"):
        return "-" if x is None else fmt.format(x)

    print(
        f"{'seed':>6} {'connected':>9} {'min_l2':>8} {'t_disc':>7} {'l2_end':>7} {'est_end':>7} "
        f"{'form_err':>8} {'hf>10Hz':>7}"
    )
    for r in summary["runs"]:
        print(
            f"{r['seed']:>6} {str(r['connected']):>9} {f(r['min_lambda2']):>8} {f(r['t_disconnect'], '{:.3f}'):>7} "
            f"{f(r['lambda2_final']):>7} {f(r['estimate_final']):>7} {f(r['formation_error_final']):>8} "
            f"{f(r['hf_power_ratio']):>7}"
        )
    pd = summary["p_disconnect"]
    print(
        f"P(disconnect) = {pd['estimate']:.3f}  95% CI [{pd['ci95'][0]:.3f}, {pd['ci95'][1]:.3f}]  "
        f"({pd['disconnected']}/{pd['runs']} runs)"
    )
    for rec in summary.get("records", []):
        print(f"recorded seed {rec['seed']}: {rec['path']} ({rec['messages']} messages)")
    sys.stdout.flush()
