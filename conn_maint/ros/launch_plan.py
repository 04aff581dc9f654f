"""What ``ros2 launch conn_maint mission.launch.py`` starts, without launch itself (testable).

The launch file hands its arguments to ``plan``, which resolves them as ``conn-maint run`` does
(scenario or preset, then ``robots``, ``duration``, ``seed`` and ``set`` on top, then the mode),
checks the recording's path as the supervisor does, writes the resolved scenario and the Fast DDS
profile into a private run folder, and returns every process: the nodes ``node_commands`` gives
the supervisor, and ``mission_start``, the supervisor's start handshake as a node. The launch
file turns each into a ``launch_ros.actions.Node`` and ends the launch when the core exits.
"""

from __future__ import annotations

import argparse
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import yaml

from ..core import config
from . import dds
from .supervisor import (
    MONITOR_PROCESSES,
    RUNDIR_PREFIX,
    Launch,
    live_view_args,
    new_run_id,
    node_commands,
    remove_stale_rundirs,
    rundir_root,
)

MODES = ("lockstep", "realtime", "async")
# launch argument -> (default, description); every one is a string, as launch passes them
ARGUMENTS = {
    "scenario": ("", "a scenario YAML file (empty: the preset)"),
    "preset": ("reference", "reference, paper, calibrated or stress (when no scenario is given)"),
    "robots": ("", "team size N (empty: the scenario's)"),
    "duration": ("", "mission length in s of sim time (empty: the scenario's)"),
    "seed": ("", "the run's seed (empty: the scenario's)"),
    "set": ("", "more settings, 'key=value' separated by spaces (as conn-maint run --set)"),
    "mode": ("lockstep", "lockstep, realtime or async (ros.mode)"),
    "out": ("mission.mcap", "the recording (grows under <out>.partial until the mission ends)"),
    "namespace": ("", "the team's namespace, e.g. team1 (empty: none)"),
    "run_id": ("", "the run's id (empty: a new one)"),
    "robots_per_process": ("", "robots sharing one process (empty: as conn-maint run)"),
    "localhost": ("true", "discovery on this machine only (false: the network)"),
    "foxglove": ("", "a port: the monitor serves a Foxglove live view there (0: a free one)"),
    "rosbag2": (
        "false",
        "true: the recording as a rosbag2 folder (out/metadata.yaml beside the MCAP)",
    ),
}


class PlanError(ValueError):
    """A launch argument that cannot make a mission; the message names it."""


@dataclass
class Process:
    name: str  # as the supervisor names its children: core, robot_3, robots_0-1, mission_start
    executable: str  # a console script of conn_maint (``ros2 run conn_maint <executable>``)
    arguments: list[str]
    ros_arguments: list[str]


@dataclass
class Plan:
    cfg: config.Config
    run_id: str
    out: Path
    rundir: Path
    env: dict[str, str]
    processes: list[Process] = field(default_factory=list)
    bag_folder: Path | None = None  # rosbag2:=true: metadata.yaml goes here once out is complete

    def finish(self, core_exit: int) -> Path:
        """Where the record is once the core exited: ``out`` after a complete mission (with its
        metadata.yaml, for a bag folder), else ``<out>.partial``."""
        if core_exit != 0 or not self.out.exists():
            return Path(f"{self.out}.partial")
        if self.bag_folder is not None:
            from ..recording import rosbag2

            return rosbag2.write_metadata(self.out)
        return self.out

    @property
    def core(self) -> str:
        """The process whose exit ends the mission (it holds the monitor)."""
        return next(p.name for p in self.processes if p.name in MONITOR_PROCESSES)


def resolve(args: dict[str, str]) -> config.Config:
    """The configuration the arguments name, as ``conn-maint run`` resolves it."""
    from ..cli import common

    ns = argparse.Namespace(
        sets=args["set"].split(),
        preset=None if args["scenario"] else args["preset"],
        scenario=args["scenario"] or None,
        ideal=False,
        **dict.fromkeys(common._FLAGS),
    )
    for key, cast in (("robots", int), ("duration", float), ("seed", int)):
        if args[key]:
            try:
                setattr(ns, key, cast(args[key]))
            except ValueError:
                raise PlanError(f"{key}:={args[key]!r}: not a number") from None
    if args["mode"] not in MODES:
        raise PlanError(f"mode:={args['mode']!r}: expected one of {', '.join(MODES)}")
    try:
        cfg, _ = common.resolve_config(ns)
    except common.UsageError as exc:
        raise PlanError(str(exc)) from None
    return cfg.replace(**{"ros.mode": args["mode"]})


def check_out(cfg, out: str, rosbag2: bool) -> tuple[Path, Path | None]:
    """The recording's path (and, with rosbag2, the new bag folder it is in), refused as
    ``conn-maint run`` refuses it."""
    from ..cli import common
    from ..recording import topics

    if not out:
        raise PlanError("out:='': give the recording a file name")
    folder = None
    try:
        if rosbag2:
            folder, out = common.make_bag_folder(out)
        path = common.check_writable(str(out), "a recording")
        common.check_no_partial(path)
        common.check_space(path, topics.run_bytes(cfg))
    except common.UsageError as exc:
        common.remove_if_empty(folder)
        raise PlanError(str(exc)) from None
    return path.resolve(), folder and folder.resolve()


def _process(name: str, argv: list[str]) -> Process:
    """A supervisor child's argv (python -m conn_maint.ros.<node> ARGS --ros-args ROS_ARGS)."""
    module = argv[argv.index("-m") + 1]
    rest = argv[argv.index("-m") + 2 :]
    cut = rest.index("--ros-args")
    return Process(name, module.rsplit(".", 1)[-1], rest[:cut], rest[cut + 1 :])


def _default_robots_per_process(robots: int) -> int:
    from ..cli.run import default_robots_per_process

    return default_robots_per_process(robots)


class Options(NamedTuple):
    """The launch arguments beyond the configuration, parsed (a bad one is a PlanError before
    anything is made)."""

    namespace: str  # "" or "/team1"
    run_id: str
    robots_per_process: int  # 0: as conn-maint run decides
    localhost: bool
    rosbag2: bool
    foxglove: int | None


def options(args: dict[str, str]) -> Options:
    from ..cli import common
    from ..cli.run import normal_namespace

    try:
        namespace = normal_namespace(args["namespace"])
    except common.UsageError as exc:
        raise PlanError(str(exc)) from None
    k = args["robots_per_process"]
    if k and (not k.isdigit() or int(k) < 1):
        raise PlanError(f"robots_per_process:={k!r}: a whole number >= 1")
    return Options(
        namespace,
        args["run_id"] or new_run_id(),
        int(k) if k else 0,
        _true(args["localhost"]),
        _true(args["rosbag2"]),
        _port(args["foxglove"]),
    )


def plan(args: dict[str, str]) -> Plan:
    """Every process of the mission the launch arguments describe (``ARGUMENTS``)."""
    args = {k: str(args.get(k, default)).strip() for k, (default, _) in ARGUMENTS.items()}
    cfg = resolve(args)
    opt = options(args)
    out, bag_folder = check_out(cfg, args["out"], opt.rosbag2)  # the last check: it makes files
    remove_stale_rundirs()
    rundir = Path(tempfile.mkdtemp(prefix=f"{RUNDIR_PREFIX}{os.getpid()}_", dir=rundir_root()))
    scenario_file = rundir / "scenario.yaml"
    scenario_file.write_text(yaml.safe_dump(cfg.to_dict(), sort_keys=False))
    env = (
        {}
        if os.environ.get(dds.PROFILE_ENV)
        else dds.write_profile(rundir, cfg.robots, cfg.radio_steps, opt.localhost)
    )
    processes = _processes(cfg, opt, str(scenario_file), str(out))
    return Plan(cfg, opt.run_id, out, rundir, env, processes, bag_folder)


def _processes(cfg, opt: Options, scenario_file: str, out: str) -> list[Process]:
    """The supervisor's children, then mission_start."""
    per_process = opt.robots_per_process or _default_robots_per_process(cfg.robots)
    monitor_args = live_view_args(opt.foxglove, opt.localhost)
    launch = Launch(scenario_file, out, opt.run_id, opt.namespace, per_process, (), monitor_args)
    processes = [_process(name, argv) for name, argv in node_commands(cfg, launch)]
    common = ["-p", f"scenario_file:={scenario_file}", "-p", f"run_id:={opt.run_id}"]
    if opt.namespace:
        common = ["-r", f"__ns:={opt.namespace}", *common]
    processes.append(Process("mission_start", "mission_start", [], common))
    return processes


def _port(text: str) -> int | None:
    if not text:
        return None
    if not text.isdigit() or int(text) > 65535:
        raise PlanError(f"foxglove:={text!r}: a port is 0..65535")
    return int(text)


def _true(text: str) -> bool:
    if text.lower() not in ("true", "false", "1", "0", "yes", "no"):
        raise PlanError(f"{text!r}: expected true or false")
    return text.lower() in ("true", "1", "yes")
