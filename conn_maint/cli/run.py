"""conn-maint run: one mission through the distributed system (world, relay, monitor, N robots)."""

from __future__ import annotations

import json
import re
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
    _add_deployment_arguments(parser)


def _add_deployment_arguments(parser) -> None:
    """Where the mission's parts run, how ticks are released, how robots share processes."""
    parser.add_argument(
        "--part",
        default="all",
        metavar="PART",
        help="start only part of the mission on this machine: core (world, relay, monitor), "
        "robots:A-B (robot ids A..B) or all; parts join one mission by --run-id and --domain-id",
    )
    parser.add_argument(
        "--run-id",
        metavar="ID",
        help="the mission's run id (default: a random one; every part "
        "of a mission over several machines needs the same)",
    )
    pace = parser.add_mutually_exclusive_group()
    pace.add_argument(
        "--realtime",
        action="store_true",
        help="release each radio tick on the wall clock (sim time = wall time; ros.mode = "
        "realtime); late ticks are counted",
    )
    pace.add_argument(
        "--async",
        dest="asynchronous",
        action="store_true",
        help="every node on its own wall-clock timer with the latest values it has, no waiting "
        "(ros.mode = async); not equal to sim by nature",
    )
    parser.add_argument(
        "--robots-per-process",
        type=int,
        default=1,
        metavar="K",
        help="run K robot nodes in one process on one executor (1: one process per robot)",
    )
    parser.add_argument(
        "--allow-robot-failures",
        action="store_true",
        help="a robot that dies mid-mission (the "
        "others go on) does not make the exit code non-zero (default: exit 4)",
    )


def _with_mode(cfg, args):
    """ros.mode from --realtime / --async (over the scenario's)."""
    if args.realtime:
        return cfg.replace(**{"ros.mode": "realtime"})
    if args.asynchronous:
        return cfg.replace(**{"ros.mode": "async"})
    return cfg


def main(args) -> int:
    from ..ros import supervisor

    cfg, _ = common.resolve_config(args)
    cfg = _with_mode(cfg, args)
    _check_run_arguments(cfg, args)
    part = _part(args, cfg)
    out = _check_outputs(cfg, args) if part.core else None
    progress = supervisor.progress_line if sys.stderr.isatty() else None
    code = supervisor.supervise(
        cfg,
        str(out) if out else "",
        domain_id=args.domain_id,
        localhost=not args.network,
        show_progress=progress,
        allow_robot_failures=args.allow_robot_failures,
        robots_per_process=args.robots_per_process,
        part=part,
        run_id=args.run_id,
    ).code
    if code not in (0, supervisor.EXIT_ROBOT_FAILED) or not part.core:
        return code
    # a mission that lost robots still has a complete record
    summary = supervisor.summary_json(str(out))
    summary["config"] = cfg.to_dict()
    summary["record"] = str(out)
    if args.summary_out:
        files.write_text(args.summary_out, json.dumps(summary, indent=2) + "\n")
    if args.json:
        print(json.dumps(summary))
    else:
        _print_summary(summary, out, args.summary_out)
    return code


def _check_run_arguments(cfg, args) -> None:
    if args.robots_per_process < 1:
        raise common.UsageError(f"--robots-per-process {args.robots_per_process}: must be >= 1")
    if cfg.steps % cfg.radio_steps:
        raise common.UsageError(
            f"duration / dt = {cfg.steps} steps is not a whole number of radio ticks of "
            f"{cfg.radio_steps} steps (radio.period = {cfg.radio.period:g} s): a distributed run "
            "ends on a tick"
        )
    if args.domain_id is not None and not 0 <= args.domain_id <= 232:
        raise common.UsageError(f"--domain-id {args.domain_id}: must be in [0, 232]")
    if args.run_id is not None and not re.fullmatch(r"[A-Za-z0-9_-]{1,64}", args.run_id):
        raise common.UsageError(f"--run-id {args.run_id!r}: 1 to 64 letters, digits, '_' or '-'")


def _part(args, cfg):
    """This machine's part of the mission; a part needs the run id and domain all parts share."""
    from ..ros import supervisor

    try:
        part = supervisor.Part.parse(args.part, cfg.robots)
    except supervisor.SupervisorError as exc:
        raise common.UsageError(str(exc)) from None
    if not part.whole and (args.run_id is None or args.domain_id is None):
        raise common.UsageError(
            f"--part {args.part}: give every part of the mission the same --run-id and "
            "--domain-id (and --network to reach other machines)"
        )
    return part


def _check_outputs(cfg, args):
    from ..recording import topics

    if args.out == "":
        raise common.UsageError("--out '': give the recording a file name")
    out = common.check_writable(args.out, RECORDING)
    common.check_space(out, topics.run_bytes(cfg.robots, cfg.steps))
    if args.summary_out:
        common.check_writable(args.summary_out)
    common.check_distinct(
        {
            "--out": out,
            "--out while it grows": files.partial_path(out),
            "--summary-out": args.summary_out,
        }
    )
    return out


# why a recording must be a regular file
RECORDING = "a recording (it grows under <name>.partial and is renamed into place when complete)"


def _print_summary(summary: dict, out, summary_out) -> None:
    r = summary["runs"][0]
    print(
        f"connected: {r['connected']}  min lambda2: {r['min_lambda2']:.4f}  final lambda2: "
        f"{r['lambda2_final']:.4f}  final estimate: {r['estimate_final']:.4f}  "
        f"({summary['steps_recorded']}/{summary['steps_expected']} steps recorded)"
    )
    if summary["equal_to_batch"] is not None:
        kept = "kept" if summary["equal_to_batch"] else f"NOT kept ({summary['deviations']})"
        print(f"{summary['mode']}: result equal to conn-maint sim: {kept}")
    rt = summary.get("realtime")
    if rt:
        print(
            f"realtime: {rt['late_ticks']} of {rt['ticks']} radio ticks late "
            f"(> {1e3 * rt['late_tolerance_s']:g} ms), worst "
            f"{1e3 * rt['worst_lateness_s']:.2f} ms, at a radio period of "
            f"{1e3 * rt['radio_period_s']:g} ms"
        )
    for f in summary["robot_failures"]:
        print(
            f"robot_{f['robot']} failed: out of the graph from t = {f['t']:.3f} s ({f['reason']})"
        )
    print(f"record:  {out}")
    if summary_out:
        print(f"summary: {summary_out}")


def standalone_main(argv=None) -> int:
    """The ``supervisor`` console script (and launch_scripts/supervisor.py): ``conn-maint run``
    under the supervisor's own name."""
    import argparse

    from .main import guarded

    parser = argparse.ArgumentParser(prog="supervisor", description=HELP)
    add_arguments(parser)
    return guarded("supervisor", main, parser.parse_args(argv))
