"""The supervisor: starts world, relay, monitor and N robots as separate processes, waits until
every node is discovered and ready, starts the lockstep, shows progress, and shuts everything down.

Isolation: each run gets its own ROS_DOMAIN_ID (a free one, held by a lock file for the run's
duration, unless ``--domain-id`` is given) and localhost-only discovery
(ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) unless ``--network`` is given. One DDS participant per
process: the supervisor's own node only listens for ready/progress and sends start.
"""

from __future__ import annotations

import fcntl
import math
import os
import random
import re
import secrets
import shutil
import signal
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from ..errors import ConnMaintError
from ..launch.children import ProcessGroup

NODES = ("world", "relay", "monitor")
EXIT_ROBOT_FAILED = (
    4  # the mission ran to its end, but robots failed (and --allow-robot-failures was not given)
)
DOMAIN_LOCK_DIR = Path(tempfile.gettempdir()) / "conn_maint_domains"
DOMAIN_RANGE = range(1, 101)  # 0 is everybody's default; Fast DDS ports stay valid up to 232


class SupervisorError(ConnMaintError, RuntimeError):
    pass


class DomainLease:
    """Hold a ROS_DOMAIN_ID for this process: an exclusive lock on a file per id."""

    def __init__(self, domain_id: int | None = None):
        DOMAIN_LOCK_DIR.mkdir(parents=True, exist_ok=True)
        ids = (
            [domain_id]
            if domain_id is not None
            else random.sample(list(DOMAIN_RANGE), len(DOMAIN_RANGE))
        )
        self.fh = None
        for d in ids:
            fh = open(DOMAIN_LOCK_DIR / f"{d}.lock", "w")  # noqa: SIM115 - held for the run
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                fh.close()
                continue
            self.fh, self.domain_id = fh, d
            return
        raise SupervisorError(
            f"no free ROS_DOMAIN_ID in {ids[0]}..{ids[-1]} (all held by other runs)"
            if domain_id is None
            else f"ROS_DOMAIN_ID {domain_id} is in use by another run"
        )

    def release(self) -> None:
        if self.fh is not None:
            fcntl.flock(self.fh, fcntl.LOCK_UN)
            self.fh.close()
            self.fh = None


RUNDIR_PREFIX = "conn_maint_run_"  # + the supervisor's pid: a folder whose owner is gone is stale


def remove_stale_rundirs() -> None:
    """Remove the temporary folders of supervisors that died without cleaning up (SIGKILL)."""
    for d in Path(tempfile.gettempdir()).glob(RUNDIR_PREFIX + "*"):
        pid = d.name[len(RUNDIR_PREFIX) :].split("_", 1)[0]
        if pid.isdigit() and not _alive(int(pid)):
            shutil.rmtree(d, ignore_errors=True)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def new_run_id() -> str:
    return f"run-{secrets.token_hex(6)}"


def node_commands(
    cfg, scenario_file: str, out: str, run_id: str = ""
) -> list[tuple[str, list[str]]]:
    """(name, argv) of every child; each is ``python -m conn_maint.ros.<node>`` with ROS
    arguments."""
    py = [sys.executable, "-m"]
    common = ["-p", f"scenario_file:={scenario_file}", "-p", f"run_id:={run_id}"]
    cmds = [
        (
            "world",
            py + ["conn_maint.ros.world_node", "--ros-args", "-r", "__node:=world"] + common,
        ),
        (
            "relay",
            py + ["conn_maint.ros.relay_node", "--ros-args", "-r", "__node:=relay"] + common,
        ),
        (
            "monitor",
            py
            + ["conn_maint.ros.monitor_node", "--ros-args", "-r", "__node:=monitor"]
            + common
            + ["-p", f"out:={out}"],
        ),
    ]
    for i in range(cfg.robots):
        cmds.append(
            (
                f"robot_{i}",
                py
                + [
                    "conn_maint.ros.robot_node",
                    "--ros-args",
                    "-r",
                    "__node:=robot",
                    "-r",
                    f"__ns:=/robot_{i}",
                ]
                + common
                + ["-p", f"robot_id:={i}"],
            )
        )
    return cmds


def expected_ready(cfg) -> set[str]:
    return {"/world", "/relay", "/monitor"} | {f"/robot_{i}/robot" for i in range(cfg.robots)}


@dataclass
class MissionResult:
    code: int
    wall_s: float = float("nan")  # start signal to mission complete
    lockstep_steps_per_s: float = float("nan")  # as the world measured its own stepping
    startup_s: float = float("nan")
    run_id: str = ""
    robot_failures: list = field(
        default_factory=list
    )  # health.Failure, as the world declared them


class _Interrupted(Exception):
    def __init__(self, signum):
        self.signum = signum


def supervise(
    cfg,
    out: str,
    domain_id: int | None = None,
    localhost: bool = True,
    show_progress=None,
    log=None,
    allow_robot_failures: bool = False,
    watch=None,
) -> MissionResult:
    """Run one mission through the distributed system; ``result.code`` is the supervisor's exit
    code.

    A robot process that dies mid-mission does not stop it: the world declares the robot failed
    after ``ros.robot_timeout`` and the others go on. The code is then EXIT_ROBOT_FAILED unless
    ``allow_robot_failures``; world, relay or monitor dying stops the mission. ``watch(children,
    step)``, if given, is called between spins during the mission (benchmarks sample the children's
    memory with it)."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.node import Node
    from rclpy.signals import SignalHandlerOptions
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String

    from ..recording import health
    from . import graph_topics as gt
    from . import qos

    log = log or (lambda s: print(s, file=sys.stderr, flush=True))
    lease = DomainLease(domain_id)
    # The children inherit these; the supervisor's own participant reads them at rclpy.init.
    # Restored after.
    saved_env = {k: os.environ.get(k) for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE")}
    os.environ["ROS_DOMAIN_ID"] = str(lease.domain_id)
    if localhost:
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    group = ProcessGroup(out=sys.stderr)  # stdout is for results (e.g. --json)
    remove_stale_rundirs()
    rundir = tempfile.mkdtemp(prefix=f"{RUNDIR_PREFIX}{os.getpid()}_")
    scenario_file = os.path.join(rundir, "scenario.yaml")
    Path(scenario_file).write_text(yaml.safe_dump(cfg.to_dict(), sort_keys=False))

    def on_signal(signum, _frame):
        raise _Interrupted(signum)

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    code = 1
    result = MissionResult(code, run_id=new_run_id())
    rclpy_up = False
    robots_gone: set[str] = set()  # robot processes that ended mid-mission
    try:
        log(
            f"supervisor: ROS_DOMAIN_ID={lease.domain_id}, discovery "
            f"{'localhost only' if localhost else 'network'}, {cfg.robots} robots, {cfg.steps} "
            "steps, "
            f"run id {result.run_id}"
        )
        for name, argv in node_commands(cfg, scenario_file, out, result.run_id):
            child = group.start(name, argv)
            log(f"supervisor: started {name} pid {child.pid}")
        # The supervisor handles SIGINT/SIGTERM itself (graded shutdown of its children); rclpy's
        # own handler would shut the context down under it, so it is not installed.
        rclpy.init(domain_id=lease.domain_id, signal_handler_options=SignalHandlerOptions.NO)
        rclpy_up = True
        node = Node("supervisor")
        ready: set[str] = set()
        progress = {"step": 0, "lambda2": float("nan")}
        suffix = gt.ready_data("", result.run_id)

        def on_ready(m):
            if m.data.endswith(suffix):  # another run's (or a stray) announcement does not count
                ready.add(m.data[: -len(suffix)])

        node.create_subscription(String, gt.READY, on_ready, qos.LATCHED)

        def on_progress(m):
            if (
                list(m.name[:3]) == ["step", "steps", "lambda2"]
                and len(m.position) >= 3
                and all(map(math.isfinite, m.position[:3]))
            ):
                progress["step"], progress["lambda2"] = int(m.position[0]), m.position[2]

        node.create_subscription(JointState, gt.PROGRESS, on_progress, qos.CONTROL)

        def on_status(m):
            try:
                failed = health.failures_of(m, cfg.robots, result.run_id)
            except health.BadHealth:
                return
            for f in failed.values():
                if all(g.robot != f.robot for g in result.robot_failures):
                    result.robot_failures.append(f)
                    log(
                        f"supervisor: robot_{f.robot} declared failed by the world: left the "
                        "graph at step "
                        f"{f.left_graph_at_step} (t = {f.left_graph_at_step * cfg.dt:.3f} s): "
                        f"{f.reason}"
                    )

        node.create_subscription(DiagnosticArray, health.ROBOT_STATUS, on_status, qos.LATCHED)
        start_pub = node.create_publisher(String, gt.START, qos.LATCHED)

        want = expected_ready(cfg)
        t0 = time.monotonic()
        while ready < want:
            rclpy.spin_once(node, timeout_sec=0.05)
            if group.exited():
                raise SupervisorError(_exit_report(group, "exited during start-up"))
            if time.monotonic() - t0 > cfg.ros.startup_timeout:
                raise SupervisorError(
                    f"start-up: not ready after {cfg.ros.startup_timeout} s: "
                    f"{sorted(want - ready)}"
                )
        result.startup_s = time.monotonic() - t0
        log(f"supervisor: all {len(want)} nodes ready after {result.startup_s:.1f} s; starting")
        start_pub.publish(String(data=gt.start_data(result.run_id)))
        t_start = time.monotonic()
        last_show = 0.0
        monitor = next(c for c in group.children if c.name == "monitor")
        while monitor.alive():
            rclpy.spin_once(node, timeout_sec=0.05)
            for c in group.exited():
                if c.name.startswith("robot_") and c.name not in robots_gone:
                    robots_gone.add(c.name)
                    log(
                        f"supervisor: {c.name} (pid {c.pid}) exit {c.returncode} mid-mission; the "
                        "others go on "
                        "(the world declares it failed after ros.robot_timeout = "
                        f"{cfg.ros.robot_timeout} s)"
                    )
            others_failed = [
                c
                for c in group.exited()
                if c.name != "monitor" and not c.name.startswith("robot_")
            ]
            if others_failed:
                raise SupervisorError(_exit_report(group, "stopped before the mission ended"))
            if watch:
                watch(group.children, progress["step"])
            now = time.monotonic()
            if show_progress and now - last_show > 0.2:
                last_show = now
                show_progress(
                    progress["step"],
                    cfg.steps,
                    cfg.dt,
                    progress["step"] / max(now - t_start, 1e-9),
                    progress["lambda2"],
                )
        wall = result.wall_s = time.monotonic() - t_start
        if monitor.returncode != 0:
            raise SupervisorError(_exit_report(group, "monitor failed"))
        if show_progress:
            show_progress(
                cfg.steps,
                cfg.steps,
                cfg.dt,
                cfg.steps / max(wall, 1e-9),
                progress["lambda2"],
                final=True,
            )
        log(
            f"supervisor: mission complete: {cfg.steps} steps in {wall:.1f} s "
            f"({cfg.steps / max(wall, 1e-9):.0f} steps/s, real-time factor "
            f"{cfg.duration / max(wall, 1e-9):.2f})"
        )
        rclpy.spin_once(node, timeout_sec=0.05)  # the last status, if it is still on its way
        code = 0
        if result.robot_failures or robots_gone:
            failed = sorted({f"robot_{f.robot}" for f in result.robot_failures} | robots_gone)
            if allow_robot_failures:
                log(f"supervisor: robot failures allowed (--allow-robot-failures): {failed}")
            else:
                log(
                    f"supervisor: error: robot(s) failed during the mission: {failed} "
                    f"(exit {EXIT_ROBOT_FAILED}; --allow-robot-failures accepts this)"
                )
                code = EXIT_ROBOT_FAILED
    except _Interrupted as exc:
        log(f"supervisor: {signal.Signals(exc.signum).name} received: stopping every node")
        code = 130 if exc.signum == signal.SIGINT else 143
    except SupervisorError as exc:
        log(f"supervisor: error: {exc}")
        code = 1
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        group.shutdown()
        if code in (0, EXIT_ROBOT_FAILED):
            # robots that died were handled above; the others must have ended cleanly
            code = max(
                code,
                group.worst_exit(
                    ignore=robots_gone | {f"robot_{f.robot}" for f in result.robot_failures}
                ),
            )
        if rclpy_up:
            rclpy.try_shutdown()
        lease.release()
        shutil.rmtree(rundir, ignore_errors=True)
        for k, v in saved_env.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
        world = next((c for c in group.children if c.name == "world"), None)
        for line in world.lines if world else []:
            m = re.search(r"lockstep (\d+) steps/s", line)
            if m:
                result.lockstep_steps_per_s = float(m.group(1))
    result.code = code
    return result


def _exit_report(group, what: str) -> str:
    dead = group.exited()
    parts = [
        f"{c.name} (pid {c.pid}) exit {c.returncode}" + (f": {c.lines[-1]}" if c.lines else "")
        for c in dead
    ]
    return f"{what}: " + "; ".join(parts)


def summary_json(path: str) -> dict:
    from ..recording import summary

    return summary.from_bag(path)


def progress_line(step, steps, dt, rate, l2, final=False):
    sys.stderr.write(
        f"\rt = {step * dt:6.3f} s  step {step}/{steps}  {rate:7.0f} steps/s  lambda2 = {l2:.4f}  "
        " "
    )
    if final:
        sys.stderr.write("\n")
    sys.stderr.flush()


def main(argv=None) -> int:
    """Entry point of launch_scripts/supervisor.py: the same arguments as ``conn-maint run``."""
    import argparse

    from ..cli import run as run_verb

    parser = argparse.ArgumentParser(prog="supervisor", description=run_verb.HELP)
    run_verb.add_arguments(parser)
    args = parser.parse_args(argv)
    from ..cli import common

    try:
        return run_verb.main(args)
    except common.UsageError as exc:
        print(f"supervisor: error: {exc}", file=sys.stderr)
        return common.EXIT_USAGE
