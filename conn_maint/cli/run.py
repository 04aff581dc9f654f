"""conn-maint run: one mission through the distributed system (world, relay, monitor, N robots)."""

from __future__ import annotations

import json
import sys

from .. import files
from . import common

HELP = "run a mission as separate ROS 2 processes (lockstep) and record it to MCAP"


def add_arguments(parser) -> None:
    common.add_scenario_arguments(parser)
    parser.add_argument(
        "--out", default="run.mcap", metavar="FILE.mcap", help="the monitor's recording"
    )
    parser.add_argument(
        "--domain-id", type=int, default=None, help="ROS_DOMAIN_ID (default: a free one)"
    )
    parser.add_argument(
        "--network",
        action="store_true",
        help="discover beyond localhost (default: localhost only)",
    )
    parser.add_argument(
        "--json",
        action="store_true",
        help="print the summary (as sim --json) computed from the recording",
    )
    parser.add_argument(
        "--summary-out", metavar="FILE.json", help="also write the summary to a file"
    )
    parser.add_argument(
        "--allow-robot-failures",
        action="store_true",
        help="a robot that dies mid-mission (the "
        "others go on) does not make the exit code non-zero (default: exit 4)",
    )


def main(args) -> int:
    from ..recording import topics
    from ..ros import supervisor

    cfg, _ = common.resolve_config(args)
    if args.out == "":
        raise common.UsageError("--out '': give the recording a file name")
    out = common.check_writable(args.out)
    common.check_space(out, topics.run_bytes(cfg.robots, cfg.steps))
    if args.summary_out:
        common.check_writable(args.summary_out)
    if args.domain_id is not None and not 0 <= args.domain_id <= 232:
        raise common.UsageError(f"--domain-id {args.domain_id}: must be in [0, 232]")
    progress = supervisor.progress_line if sys.stderr.isatty() else None
    code = supervisor.supervise(
        cfg,
        str(out),
        domain_id=args.domain_id,
        localhost=not args.network,
        show_progress=progress,
        allow_robot_failures=args.allow_robot_failures,
    ).code
    if code not in (0, supervisor.EXIT_ROBOT_FAILED):
        return code
    summary = supervisor.summary_json(
        str(out)
    )  # a mission that lost robots still has a complete record
    summary["config"] = cfg.to_dict()
    summary["record"] = str(out)
    if args.summary_out:
        files.write_text(args.summary_out, json.dumps(summary, indent=2) + "\n")
    if args.json:
        print(json.dumps(summary))
    else:
        r = summary["runs"][0]
        print(
            f"connected: {r['connected']}  min lambda2: {r['min_lambda2']:.4f}  final lambda2: "
            f"{r['lambda2_final']:.4f}  final estimate: {r['estimate_final']:.4f}  "
            f"({summary['steps_recorded']}/{summary['steps_expected']} steps recorded)"
        )
        for f in summary["robot_failures"]:
            print(
                f"robot_{f['robot']} failed: out of the graph from t = {f['t']:.3f} s "
                f"({f['reason']})"
            )
        print(f"record:  {out}")
        if args.summary_out:
            print(f"summary: {args.summary_out}")
    return code
