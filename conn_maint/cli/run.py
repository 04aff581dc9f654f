"""conn-maint run: one mission through the distributed system (world, relay, monitor, N robots)."""

from __future__ import annotations

import json
import math
import re
import sys
from pathlib import Path

from .. import files
from . import common

HELP = "run a mission as separate ROS 2 processes (lockstep) and record it to MCAP"


ROS_ARGUMENTS = (
    "ROS arguments: everything after --ros-args (up to a --) goes to every node of the mission, "
    "as rcl reads it: remaps, --log-level, --params-file, -p NAME:=VALUE. Two mean something to "
    "the mission itself: -r __ns:=/NAME is --namespace NAME, and -p KEY:=VALUE of a "
    "configuration key is --set KEY=VALUE (so the scenario every node reads holds it)."
)


def add_arguments(parser) -> None:
    parser.epilog = ROS_ARGUMENTS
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
    common.add_rosbag2(parser)
    common.add_foxglove(parser, "the monitor serves the recorded topics")
    _add_deployment_arguments(parser)


def _add_deployment_arguments(parser) -> None:
    """Where the mission's parts run, how ticks are released, how robots share processes."""
    parser.add_argument(
        "--namespace",
        metavar="NAME",
        help="the team's ROS namespace: every node and topic under /NAME (default: none); "
        "several teams share a domain under several namespaces (= --ros-args -r __ns:=/NAME)",
    )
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
        default=None,
        metavar="K",
        help="run K robot nodes in one process on one executor (default: 1 up to 10 robots, "
        "then as many as keep the robots in 10 processes; 1: one process per robot)",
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
    from ..processes import environment

    environment.check(localhost=not args.network)  # before rcl is loaded (it exits on a wrong RMW)
    from ..ros import supervisor

    namespace, sets, ros_args = ros_arguments(getattr(args, "ros_args", []), args.namespace)
    args.sets = [*args.sets, *sets]
    cfg, _ = common.resolve_config(args)
    cfg = _with_mode(cfg, args)
    _check_run_arguments(cfg, args)
    part = _part(args, cfg)
    bag_folder = None
    if args.rosbag2 and part.core:
        bag_folder, inner = common.make_bag_folder(args.out)
        args.out = str(inner)
    try:
        out = _check_outputs(cfg, args) if part.core else None
    except common.UsageError:
        common.remove_if_empty(bag_folder)
        raise
    progress = supervisor.progress_line if sys.stderr.isatty() else None
    with common.lock_outputs({"--out": out, "--summary-out": args.summary_out}):
        result = supervisor.supervise(
            cfg,
            str(out) if out else "",
            domain_id=args.domain_id,
            localhost=not args.network,
            show_progress=progress,
            allow_robot_failures=args.allow_robot_failures,
            robots_per_process=args.robots_per_process,
            part=part,
            run_id=args.run_id,
            namespace=namespace,
            ros_args=ros_args,
            foxglove_port=args.foxglove,
        )
        if not part.core:
            return result.code
        summary = mission_summary(cfg, out, result)
        if bag_folder is not None:
            _finish_bag(summary, bag_folder, out)
        if args.summary_out:
            files.write_text(args.summary_out, json.dumps(summary, indent=2) + "\n")
    if args.json:
        print(json.dumps(summary))
    elif summary.get("runs"):
        _print_summary(summary, summary["record"], args.summary_out)
    if result.code in (0, supervisor.EXIT_ROBOT_FAILED) and not summary["record_complete"]:
        return EXIT_RECORD_SHORT  # never 0 for a record that is not whole
    return result.code


EXIT_RECORD_SHORT = 1


def _finish_bag(summary: dict, folder: Path, record: Path) -> None:
    """--rosbag2: metadata.yaml beside a complete record (a cut one stays a folder without it)."""
    from ..recording import rosbag2

    if summary.get("record_complete") and record.exists():
        rosbag2.write_metadata(record)
        summary["bag"] = str(folder)
    else:
        summary["bag"] = None
        print(
            f"conn-maint run: {folder} has no {rosbag2.METADATA}: the record did not finish",
            file=sys.stderr,
        )


def mission_summary(cfg, out, result) -> dict:
    """The summary of this run, from this run's record only: the finished one at ``out`` when the
    mission ran to its end, else what it left under ``<out>.partial``; ``complete`` false, the
    cause and the record's name when it did not, and a record of another run (its run id) is
    never summarised as this one."""
    from ..recording import bag
    from ..recording import summary as summaries
    from ..ros import supervisor

    ran = result.code in (0, supervisor.EXIT_ROBOT_FAILED)
    record = out if ran else files.partial_path(out)
    base = {"config": cfg.to_dict(), "run_id": result.run_id, "exit_code": result.code}
    cause = "" if ran else result.cause or f"the mission stopped with exit {result.code}"
    try:
        found = bag.read_run_info(record)["metadata"].get("run_id")
        if found != result.run_id:
            raise ValueError(f"{record} is the record of run {found!r}, not of this run")
        out_summary = summaries.from_bag(record)
    except (OSError, ValueError) as exc:
        what = f"no record of this run: {exc}" if ran else f"{cause}; no record: {exc}"
        return {**base, "complete": False, "record_complete": False, "record": None, "cause": what}
    out_summary.update(base, record=str(record))
    if not ran:
        out_summary.update(complete=False, record_complete=False, cause=cause)
    return out_summary


# rcl's options that take a value (rcl_arguments), and those that stand alone
_WITH_VALUE = (
    "-r",
    "--remap",
    "-p",
    "--param",
    "--params-file",
    "--log-level",
    "--log-config-file",
    "-e",
    "--enclave",
)
_ALONE = re.compile(r"--(enable|disable)-(rosout|stdout|external-lib)-logs")
# set by the supervisor for each node: --scenario, --run-id, --out and the robot's index
RESERVED = ("scenario_file", "run_id", "robot_id", "out")


def ros_arguments(ros_args: list[str], namespace: str | None):
    """What the ROS arguments given after ``--ros-args`` mean for a mission: (the team's
    namespace, "" for none; configuration keys set with ``-p KEY:=VALUE``, as --set; the rest,
    handed to every node). ``-r __ns:=/NAME`` is the namespace (as --namespace); a node's name is
    the mission's, and the parameters the supervisor sets are refused."""
    from ..core import config

    keys = set(config.flatten(config.Config()))
    sets, rest = [], []
    ns = normal_namespace(namespace) if namespace else None
    it = iter(ros_args)
    for flag in it:
        if _ALONE.fullmatch(flag):
            rest.append(flag)
            continue
        if flag not in _WITH_VALUE:
            raise common.UsageError(f"--ros-args: {flag!r} is not a ROS argument rcl knows")
        value = next(it, None)
        if value is None:
            raise common.UsageError(f"--ros-args: {flag} needs a value")
        if flag in ("-r", "--remap") and value.startswith(("__ns:=", "__node:=", "__name:=")):
            ns = _namespace_remap(value, ns)
        elif flag in ("-p", "--param") and value.split(":=", 1)[0] in keys | set(RESERVED):
            sets.append(_config_param(value))
        else:
            rest += [flag, value]
    return ns or "", sets, tuple(rest)


def _namespace_remap(value: str, ns: str | None) -> str:
    name, _, target = value.partition(":=")
    if name != "__ns":
        raise common.UsageError(
            f"--ros-args -r {value}: the mission's nodes keep their names (world, relay, monitor, "
            "robot_<i>); move the whole team with -r __ns:=/NAME"
        )
    new = normal_namespace(target)
    if ns is not None and ns != new:
        raise common.UsageError(f"--ros-args -r {value} contradicts --namespace {ns}")
    return new


def _config_param(value: str) -> str:
    key, _, text = value.partition(":=")
    if key in RESERVED:
        raise common.UsageError(
            f"--ros-args -p {key}: set by the supervisor (use --scenario, --run-id and --out)"
        )
    return f"{key}={text}"


def normal_namespace(text: str) -> str:
    """``team1`` or ``/team1`` (or ``/a/b``) as ``/team1``; UsageError unless a valid ROS
    namespace."""
    ns = "/" + text.strip("/")
    if ns == "/":
        return ""
    if not re.fullmatch(r"(/[A-Za-z_][A-Za-z0-9_]*)+", ns):
        raise common.UsageError(
            f"namespace {text!r}: each part must start with a letter or '_' and hold only "
            "letters, digits and '_'"
        )
    return ns


def default_robots_per_process(robots: int) -> int:
    """One robot per process up to 10 robots, then at most 10 robot processes: each process
    holds ~200 MB of rclpy and DDS, and more processes than cores only add scheduling."""
    return max(1, math.ceil(robots / ROBOT_PROCESSES))


ROBOT_PROCESSES = 10


def _check_run_arguments(cfg, args) -> None:
    if args.robots_per_process is None:
        args.robots_per_process = default_robots_per_process(cfg.robots)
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
    common.check_no_partial(out)
    common.check_space(out, topics.run_bytes(cfg))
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

    from .main import guarded, split_ros_args

    parser = argparse.ArgumentParser(prog="supervisor", description=HELP)
    add_arguments(parser)
    ours, ros_args = split_ros_args(list(sys.argv[1:] if argv is None else argv))
    args = parser.parse_args(ours)
    args.ros_args = ros_args
    return guarded("supervisor", main, args)
