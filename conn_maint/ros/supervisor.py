"""The supervisor: starts world, relay, monitor and N robots as separate processes, waits until
every node is discovered and ready, starts the lockstep, shows progress, and shuts everything down.

Isolation: each run gets its own ROS_DOMAIN_ID (a free one, leased for the run's duration by
``processes.domains``, unless ``--domain-id`` is given) and localhost-only discovery
(ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) unless ``--network`` is given. One DDS participant per
process: the supervisor's own node only listens for ready/progress and sends start.
"""

from __future__ import annotations

import os
import re
import secrets
import shutil
import signal
import sys
import tempfile
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from .. import files
from ..errors import ConnMaintError
from ..processes.children import ProcessGroup
from ..processes.domains import DomainLease
from ..recording import wire
from . import dds, messages
from . import graph_topics as gt

EXIT_ROBOT_FAILED = (
    4  # the mission ran to its end, but robots failed (and --allow-robot-failures was not given)
)
END_GRACE_S = 10.0  # how long the core waits for the other parts to take the end


class SupervisorError(ConnMaintError, RuntimeError):
    pass


RUNDIR_PREFIX = "conn_maint_run_"  # + the supervisor's pid: a folder whose owner is gone is stale


def rundir_root() -> Path:
    """Where supervisors keep their run's files (the resolved scenario): a private directory."""
    return files.private_dir(files.state_dir() / "runs")


def remove_stale_rundirs() -> None:
    """Remove the temporary folders of supervisors that died without cleaning up (SIGKILL)."""
    for d in rundir_root().glob(RUNDIR_PREFIX + "*"):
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


@dataclass(frozen=True)
class Part:
    """What of a mission this supervisor starts: the core (world, relay, monitor) and/or a range
    of robots. A mission over several machines is several parts with one run id and domain."""

    core: bool = True
    robots: range | None = None  # None: every robot

    @classmethod
    def parse(cls, text: str, n_robots: int) -> Part:
        """``all``, ``core``, ``robots:A-B`` or ``robots:A`` (robot ids, inclusive)."""
        if text in ("all", "core"):
            return cls(core=True, robots=None if text == "all" else range(0))
        m = re.fullmatch(r"robots:(\d+)(?:-(\d+))?", text)
        if not m:
            raise SupervisorError(f"--part {text!r}: expected all, core, robots:A-B or robots:A")
        first, last = int(m.group(1)), int(m.group(2) or m.group(1))
        if not first <= last < n_robots:
            raise SupervisorError(
                f"--part {text}: robots {first}..{last} are not in the team 0..{n_robots - 1}"
            )
        return cls(core=False, robots=range(first, last + 1))

    def robot_ids(self, n_robots: int) -> range:
        return range(n_robots) if self.robots is None else self.robots

    @property
    def whole(self) -> bool:
        return self.core and self.robots is None


@dataclass(frozen=True)
class Launch:
    """How a part's processes are started: the team's namespace, the run's scenario file, id and
    recording, and the ROS arguments every node gets besides its own."""

    scenario_file: str
    out: str
    run_id: str = ""
    namespace: str = ""  # "" or "/team1"
    robots_per_process: int = 1
    ros_args: tuple[str, ...] = ()
    monitor_args: tuple[str, ...] = ()  # the monitor's own, e.g. its Foxglove live view


def node_commands(cfg, launch: Launch, part: Part = Part()) -> list[tuple[str, list[str]]]:
    """(name, argv) of every child of ``part``; each is ``python -m conn_maint.ros.<node>`` with
    ROS arguments. The core is one process (core, ros.compose_core) or three; robots go
    ``robots_per_process`` to a process (named robot_<i> when alone, else
    robots_<first>-<last>), each robot its own node robot_<i>."""
    py = [sys.executable, "-m"]
    common = ["-p", f"scenario_file:={launch.scenario_file}", "-p", f"run_id:={launch.run_id}"]
    if launch.namespace:
        common = ["-r", f"__ns:={launch.namespace}", *common]
    common += list(launch.ros_args)

    def node(module: str, *extra: str) -> list[str]:
        return py + [f"conn_maint.ros.{module}", "--ros-args", *common, *extra]

    out = ("-p", f"out:={launch.out}", *launch.monitor_args)
    cmds = []
    if part.core and cfg.ros.compose_core:
        cmds.append(("core", node("core_node", *out)))
    elif part.core:
        cmds += [("world", node("world_node")), ("relay", node("relay_node"))]
        cmds.append(("monitor", node("monitor_node", *out)))
    robots = list(part.robot_ids(cfg.robots))
    k = launch.robots_per_process
    for ids in (robots[at : at + k] for at in range(0, len(robots), k)):
        if len(ids) == 1:
            i = ids[0]
            argv = node("robot_node", "-r", f"__node:=robot_{i}", "-p", f"robot_id:={i}")
            cmds.append((f"robot_{i}", argv))
        else:
            group = ",".join(map(str, ids))
            argv = py + ["conn_maint.ros.robot_node", "--robots", group, "--ros-args", *common]
            cmds.append((f"robots_{ids[0]}-{ids[-1]}", argv))
    return cmds


def expected_ready(cfg, part: Part = Part(), namespace: str = "") -> set[str]:
    """The nodes (fully qualified) a part waits for before the start: all of them (the core
    starts the mission), or its own robots."""
    robots = range(cfg.robots) if part.core else part.robot_ids(cfg.robots)
    core = {f"{namespace}/{name}" for name in gt.CORE} if part.core else set()
    return core | {f"{namespace}/robot_{i}" for i in robots}


MONITOR_PROCESSES = ("core", "monitor")  # the process the monitor runs in


def is_robot_process(name: str) -> bool:
    return name.startswith("robot")


def robots_of_process(name: str) -> list[int]:
    """The robot ids a robot process runs, from its name (``node_commands``): robot_<i>, or
    robots_<first>-<last>."""
    m = re.fullmatch(r"robot_(\d+)|robots_(\d+)-(\d+)", name)
    if not m:
        raise ValueError(f"{name!r} is not a robot process")
    if m.group(1) is not None:
        return [int(m.group(1))]
    return list(range(int(m.group(2)), int(m.group(3)) + 1))


def exit_reason(returncode: int) -> str:
    """How a process ended, in words: its exit code, or the signal that killed it."""
    if returncode < 0:
        try:
            name = signal.Signals(-returncode).name
        except ValueError:
            name = f"signal {-returncode}"
        return f"its process was killed by {name}"
    return f"its process exited with code {returncode}"


@dataclass
class MissionResult:
    code: int
    wall_s: float = float("nan")  # start signal to mission complete
    lockstep_steps_per_s: float = float("nan")  # as the world measured its own stepping
    startup_s: float = float("nan")
    run_id: str = ""
    # health.Failure, as the world declared them
    robot_failures: list = field(default_factory=list)
    world_counters: dict = field(default_factory=dict)  # its last /diagnostics
    cause: str = ""  # why the mission stopped before its end (the supervisor's error line)


class _Interrupted(Exception):
    def __init__(self, signum):
        self.signum = signum


class _InterruptGate:
    """SIGINT/SIGTERM as _Interrupted, raised only where the supervisor's own code runs.

    A Python handler runs at the next bytecode, which inside rclpy can be a message's conversion
    called from C++; an exception raised there comes out as pybind11's "Unable to convert call
    argument" RuntimeError, and the supervisor would end with a traceback and exit 1 instead of
    stopping its nodes and exiting 130/143. Inside ``rclpy_call()`` the signal is held and raised
    when rclpy returns (a spin returns within its 50 ms timeout)."""

    def __init__(self):
        self.inside_rclpy = False
        self.held: int | None = None

    def __call__(self, signum, _frame) -> None:
        if self.inside_rclpy:
            self.held = self.held or signum  # the first signal names the cause
            return
        raise _Interrupted(signum)

    @contextmanager
    def rclpy_call(self):
        self.inside_rclpy = True
        try:
            yield
        except Exception as exc:  # a signal held meanwhile is the cause the user gave
            if self.held is None:
                raise
            raise self._take_held() from exc
        finally:
            self.inside_rclpy = False
        if self.held is not None:
            raise self._take_held()

    def _take_held(self) -> _Interrupted:
        signum, self.held = self.held, None
        return _Interrupted(signum)


def supervise(
    cfg,
    out: str,
    domain_id: int | None = None,
    localhost: bool = True,
    show_progress=None,
    log=None,
    allow_robot_failures: bool = False,
    watch=None,
    robots_per_process: int = 1,
    part: Part = Part(),
    run_id: str | None = None,
    namespace: str = "",
    ros_args: tuple[str, ...] = (),
    foxglove_port: int | None = None,
) -> MissionResult:
    """Run one mission through the distributed system; ``result.code`` is the supervisor's exit
    code.

    A robot process that dies mid-mission does not stop it: this supervisor announces it on
    /conn_maint/gone, the world declares its robots failed at once and the others go on. The code
    is then EXIT_ROBOT_FAILED unless ``allow_robot_failures``; world, relay or monitor dying stops
    the mission. ``watch(children, step)``, if given, is called between spins during the mission
    (benchmarks sample the children's memory with it). ``part`` and ``run_id``: this machine's
    share of a mission over several machines (see Part). ``namespace`` ("" or "/team1"): the
    team's; ``ros_args``: ROS arguments every node gets besides its own; ``foxglove_port``: the
    monitor serves the recorded topics over the Foxglove WebSocket protocol there (0: a free
    port; on localhost unless not ``localhost``)."""
    options = Options(
        log or (lambda s: print(s, file=sys.stderr, flush=True)),
        show_progress,
        allow_robot_failures,
        watch,
        robots_per_process,
        part,
        run_id or new_run_id(),
        namespace,
        tuple(ros_args),
        live_view_args(foxglove_port, localhost),
    )
    lease = DomainLease(domain_id, options.run_id, core=part.core, namespace=namespace)
    return Mission(cfg, out, options).run(lease, localhost)


@dataclass(frozen=True)
class Options:
    log: object
    show_progress: object
    allow_robot_failures: bool
    watch: object
    robots_per_process: int
    part: Part
    run_id: str
    namespace: str = ""
    ros_args: tuple[str, ...] = ()
    monitor_args: tuple[str, ...] = ()


def live_view_args(port: int | None, localhost: bool) -> tuple[str, ...]:
    if port is None:
        return ()
    host = "127.0.0.1" if localhost else "0.0.0.0"
    return ("-p", f"foxglove_port:={port}", "-p", f"foxglove_host:={host}")


class Mission:
    """One mission's processes, from start-up to shutdown (``supervise``)."""

    def __init__(self, cfg, out, options: Options):
        self.cfg, self.out, self.options = cfg, out, options
        self.log, self.show_progress, self.watch = (
            options.log,
            options.show_progress,
            options.watch,
        )
        self.part = options.part
        self.result = MissionResult(1, run_id=options.run_id)
        self.group = ProcessGroup(out=sys.stderr)  # stdout is for results (e.g. --json)
        self.robots_gone: set[str] = set()  # robot processes that ended mid-mission
        self.ready: set[str] = set()
        self.digest = gt.config_digest(cfg)
        self.foreign: dict[str, str] = {}  # nodes of this run with another configuration
        self.claims: dict[str, str] = {}  # node -> host:pid of the first process announcing it
        self.twice: dict[str, set[str]] = {}  # nodes announced by two processes
        self.started = False
        self.ended: int | None = None  # the core's exit code, once it announced the end
        self.progress = wire.Progress(0, options.run_id, 0, cfg.steps, float("nan"), 0)
        self.progress_seen = time.monotonic()
        self.node = None
        self.start_pub = self.end_pub = self.gone_pub = None
        self.interrupts = _InterruptGate()

    def run(self, lease: DomainLease, localhost: bool) -> MissionResult:
        import rclpy

        rundir = tempfile.mkdtemp(prefix=f"{RUNDIR_PREFIX}{os.getpid()}_", dir=rundir_root())
        env = _MissionEnvironment(lease.domain_id, localhost)
        if env.removed:
            self.log(
                "supervisor: discovery localhost only: not passing "
                + ", ".join(env.removed)
                + " to the nodes (--network keeps them)"
            )
        env.use_profile(rundir, self.cfg, localhost, self.log)
        old = {s: signal.signal(s, self.interrupts) for s in (signal.SIGINT, signal.SIGTERM)}
        code = 1
        try:
            self.log(
                f"supervisor: ROS_DOMAIN_ID={lease.domain_id}, discovery "
                f"{'localhost only' if localhost else 'network'}, {self.cfg.robots} robots, "
                f"{self.cfg.steps} steps, run id {self.result.run_id}{self._part_label()}"
            )
            self._start_children(rundir)
            with self.interrupts.rclpy_call():
                self._open_node(lease.domain_id)
            self._wait_until_ready()
            if self.part.core:
                self._run_until_monitor_exits()
                code = self._verdict()
            else:
                code = self._run_until_the_core_ends()
        except _Interrupted as exc:
            self.result.cause = f"{signal.Signals(exc.signum).name} received"
            self.log(f"supervisor: {self.result.cause}: stopping every node")
            code = 130 if exc.signum == signal.SIGINT else 143
        except SupervisorError as exc:
            self.result.cause = str(exc)
            self.log(f"supervisor: error: {exc}")
            code = 1
        finally:
            # a second Ctrl-C while the nodes are being stopped is noted, not an abort of the
            # shutdown: the children still end in order and the summary is still written
            for s in old:
                signal.signal(s, self._already_stopping)
            self._announce_end(code)
            code = self._shut_down(code)
            if self.node is not None:
                rclpy.try_shutdown()
            lease.release()
            shutil.rmtree(rundir, ignore_errors=True)
            env.restore()
            for s, h in old.items():
                signal.signal(s, h)
        self.result.code = code
        return self.result

    def _already_stopping(self, signum, _frame) -> None:
        self.log(f"supervisor: {signal.Signals(signum).name} received: already stopping")

    def _start_children(self, rundir: str) -> None:
        remove_stale_rundirs()
        scenario_file = os.path.join(rundir, "scenario.yaml")
        Path(scenario_file).write_text(yaml.safe_dump(self.cfg.to_dict(), sort_keys=False))
        o = self.options
        launch = Launch(
            scenario_file,
            self.out,
            o.run_id,
            o.namespace,
            o.robots_per_process,
            o.ros_args,
            o.monitor_args,
        )
        for name, argv in node_commands(self.cfg, launch, self.part):
            child = self.group.start(name, argv)
            self.log(f"supervisor: started {name} pid {child.pid}")

    def _open_node(self, domain_id: int) -> None:
        """The supervisor's own participant, in the team's namespace: it only listens (ready,
        progress, robot status, the nodes' diagnostics) and sends start, gone and end."""
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.node import Node
        from rclpy.signals import SignalHandlerOptions
        from std_msgs.msg import String

        from conn_maint_interfaces.msg import Progress

        from . import qos

        # The supervisor handles SIGINT/SIGTERM itself (graded shutdown of its children); rclpy's
        # own handler would shut the context down under it, so it is not installed.
        rclpy.init(domain_id=domain_id, signal_handler_options=SignalHandlerOptions.NO)
        self.node = node = Node("supervisor", namespace=self.options.namespace or "/")
        node.create_subscription(String, gt.READY, self._on_ready, qos.LATCHED)
        node.create_subscription(Progress, gt.PROGRESS, self._on_progress, qos.CONTROL, raw=True)
        node.create_subscription(DiagnosticArray, gt.ROBOT_STATUS, self._on_status, qos.LATCHED)
        node.create_subscription(
            DiagnosticArray, gt.DIAGNOSTICS, self._on_diagnostics, qos.CONTROL
        )
        self.gone_pub = node.create_publisher(String, gt.GONE, qos.LATCHED)
        if self.part.core:
            self.start_pub = node.create_publisher(String, gt.START, qos.LATCHED)
            self.end_pub = node.create_publisher(String, gt.END, qos.LATCHED)
        else:
            node.create_subscription(String, gt.START, self._on_start, qos.LATCHED)
            node.create_subscription(String, gt.END, self._on_end, qos.LATCHED)

    def _on_ready(self, msg) -> None:
        got = gt.parse_ready(msg.data, self.result.run_id)
        if got is None:  # another run's (or a stray) announcement does not count
            return
        first = self.claims.setdefault(got.node, got.at)
        if first != got.at:
            self.twice.setdefault(got.node, {first, got.at}).add(got.at)
        if got.digest == self.digest:
            self.ready.add(got.node)
        else:
            self.foreign[got.node] = got.digest

    def _check_claims(self) -> None:
        """Two processes announcing one node of this run: two core parts, or robots started
        twice; the run cannot be one mission."""
        if self.twice:
            node, where = next(iter(sorted(self.twice.items())))
            core = node.rsplit("/", 1)[-1] in gt.CORE
            what = "two core parts of run" if core else "robots started twice in run"
            raise SupervisorError(
                f"{what} {self.result.run_id}: {node} is announced by "
                + " and ".join(sorted(where))
                + "; give each part its own robots and only one --part core (or all)"
            )

    def _on_start(self, msg) -> None:
        self.started = self.started or msg.data == gt.start_data(self.result.run_id)

    def _on_end(self, msg) -> None:
        code = gt.parse_end(msg.data, self.result.run_id)
        if code is not None:
            self.ended = code

    def _on_progress(self, data: bytes) -> None:
        progress = messages.parse_progress(data, self.result.run_id)
        if progress is not None:
            self.progress = progress
            self.progress_seen = time.monotonic()

    def _on_status(self, msg) -> None:
        from ..recording import health

        try:
            failed = health.failures_of(msg, self.cfg.robots, self.result.run_id)
        except health.BadHealth:
            return
        for f in failed.values():
            if all(g.robot != f.robot for g in self.result.robot_failures):
                self.result.robot_failures.append(f)
                self.log(
                    f"supervisor: robot_{f.robot} declared failed by the world: left the graph "
                    f"at step {f.left_graph_at_step} (t = {f.left_graph_at_step * self.cfg.dt:.3f}"
                    f" s): {f.reason}"
                )

    def _on_diagnostics(self, msg) -> None:
        from ..recording import health

        try:
            node, step, counters = health.counters_of(msg, self.result.run_id)
        except health.BadHealth:
            return
        if node == "world":
            self.result.world_counters = {"step": step, **counters}

    def _publish(self, pub, data: str) -> None:
        """A publish converts the message in C++ from Python, where a signal must not raise."""
        from std_msgs.msg import String

        msg = String(data=data)
        with self.interrupts.rclpy_call():
            pub.publish(msg)

    def _spin(self) -> None:
        import rclpy

        with self.interrupts.rclpy_call():
            rclpy.spin_once(self.node, timeout_sec=0.05)

    def _wait_until_ready(self) -> None:
        want = expected_ready(self.cfg, self.part, self.options.namespace)
        t0 = time.monotonic()
        while self.ready < want:
            self._spin()
            self._check_claims()
            if self.foreign:
                raise SupervisorError(
                    f"node(s) of run {self.result.run_id} with another configuration: "
                    + ", ".join(f"{n} (config {d})" for n, d in sorted(self.foreign.items()))
                    + f"; ours is {self.digest}: give every part the same scenario and --set"
                )
            if self.group.exited():
                raise SupervisorError(_exit_report(self.group, "exited during start-up"))
            if time.monotonic() - t0 > self.cfg.ros.startup_timeout:
                raise SupervisorError(
                    f"start-up: not ready after {self.cfg.ros.startup_timeout} s: "
                    f"{sorted(want - self.ready)}"
                )
        self.result.startup_s = time.monotonic() - t0
        self.log(
            f"supervisor: all {len(want)} nodes ready after {self.result.startup_s:.1f} s; "
            "starting"
        )

    def _run_until_monitor_exits(self) -> None:
        self._publish(self.start_pub, gt.start_data(self.result.run_id))
        t_start = time.monotonic()
        last_show = 0.0
        monitor = next(c for c in self.group.children if c.name in MONITOR_PROCESSES)
        self.progress_seen = time.monotonic()
        silence = 3 * self.cfg.ros.step_timeout + self.cfg.radio_tick
        while monitor.alive():
            self._spin()
            self._check_claims()
            self._note_robot_exits()
            if time.monotonic() - self.progress_seen > silence:
                raise SupervisorError(
                    f"no progress from the monitor for {silence:g} s (3 x ros.step_timeout + a "
                    "radio tick); the mission is stuck"
                )
            if any(
                c.name not in MONITOR_PROCESSES and not is_robot_process(c.name)
                for c in self.group.exited()
            ):
                raise SupervisorError(_exit_report(self.group, "stopped before the mission ended"))
            if self.watch:
                self.watch(self.group.children, self.progress.step)
            now = time.monotonic()
            if self.show_progress and now - last_show > 0.2:
                last_show = now
                self._show(now - t_start)
        wall = self.result.wall_s = time.monotonic() - t_start
        if monitor.returncode != 0:
            raise SupervisorError(_exit_report(self.group, "monitor failed"))
        if self.show_progress:
            self.progress = self.progress._replace(step=self.cfg.steps)
            self._show(wall, final=True)
        cfg = self.cfg
        self.log(
            f"supervisor: mission complete: {cfg.steps} steps in {wall:.1f} s "
            f"({cfg.steps / max(wall, 1e-9):.0f} steps/s, real-time factor "
            f"{cfg.duration / max(wall, 1e-9):.2f})"
        )
        self._spin()  # the last status and diagnostics, if they are still on their way

    def _run_until_the_core_ends(self) -> int:
        """A part without the core: wait for the core's start, then run the robots until the
        core announces the end (or falls silent for 3 x ros.step_timeout)."""
        t0 = time.monotonic()
        while not self.started:
            self._spin()
            if time.monotonic() - t0 > self.cfg.ros.startup_timeout:
                raise SupervisorError(
                    f"start-up: no start from the core part of run {self.result.run_id} after "
                    f"{self.cfg.ros.startup_timeout} s (same --run-id, --domain-id, --network?)"
                )
        self.log(f"supervisor: the core started run {self.result.run_id}")
        self.progress_seen = time.monotonic()
        silent_for = 3 * self.cfg.ros.step_timeout
        while self.ended is None:
            self._spin()
            self._check_claims()
            self._note_robot_exits()
            if time.monotonic() - self.progress_seen > silent_for:
                raise SupervisorError(
                    f"the core part of run {self.result.run_id} sent no progress for "
                    f"{silent_for:g} s"
                )
        self.log(f"supervisor: the core ended run {self.result.run_id} with exit {self.ended}")
        if self.ended not in (0, EXIT_ROBOT_FAILED):
            raise SupervisorError(f"the core part stopped the mission (exit {self.ended})")
        return self._verdict()

    def _announce_end(self, code: int) -> None:
        """The core tells the other parts the mission is over (latched: late joiners see it), and
        gives their supervisors up to END_GRACE_S to take it and stop reading."""
        if self.end_pub is None or self.part.whole:
            return
        self._publish(self.end_pub, gt.end_data(self.result.run_id, code))
        deadline = time.monotonic() + END_GRACE_S
        while time.monotonic() < deadline and self.end_pub.get_subscription_count():
            self._spin()

    def _part_label(self) -> str:
        p = self.part
        if p.whole:
            return ""
        robots = p.robot_ids(self.cfg.robots)
        what = "core" if p.core else f"robots {robots.start}..{robots.stop - 1}"
        return f"; this part: {what}"

    def _show(self, elapsed: float, final: bool = False) -> None:
        p = self.progress
        rate = p.step / max(elapsed, 1e-9)
        self.show_progress(p.step, self.cfg.steps, self.cfg.dt, rate, p.lambda2, final=final)

    def _note_robot_exits(self) -> None:
        """Process supervision: a robot process that ended mid-mission is announced on GONE at
        once, and the world declares its robots failed (a slow or stopped one is waited for)."""
        for c in self.group.exited():
            if is_robot_process(c.name) and c.name not in self.robots_gone:
                self.robots_gone.add(c.name)
                why = exit_reason(c.returncode)
                robots = robots_of_process(c.name)
                self._publish(self.gone_pub, gt.gone_data(self.result.run_id, robots, why))
                self.log(
                    f"supervisor: {c.name} (pid {c.pid}) exit {c.returncode} mid-mission ({why}); "
                    f"announced gone: robot(s) {robots} fail now, the others go on"
                )

    def _verdict(self) -> int:
        """0, or EXIT_ROBOT_FAILED when robots failed without --allow-robot-failures."""
        failed = sorted(
            {f"robot_{f.robot}" for f in self.result.robot_failures} | self.robots_gone
        )
        if not failed:
            return 0
        if self.options.allow_robot_failures:
            self.log(f"supervisor: robot failures allowed (--allow-robot-failures): {failed}")
            return 0
        self.log(
            f"supervisor: error: robot(s) failed during the mission: {failed} "
            f"(exit {EXIT_ROBOT_FAILED}; --allow-robot-failures accepts this)"
        )
        return EXIT_ROBOT_FAILED

    def _shut_down(self, code: int) -> int:
        """Stop every child. After a mission that ran to its end (the monitor finished the record:
        every node's last diagnostics are in it), a child that fails to end cleanly only fails its
        teardown: it is named, the mission's code stands. Also reads the world's own stepping
        rate."""
        self.group.shutdown()
        if code in (0, EXIT_ROBOT_FAILED):
            # robots that died were handled above
            declared = {f"robot_{f.robot}" for f in self.result.robot_failures}
            for c, _ in self.group.unclean(ignore=self.robots_gone | declared):
                self.log(
                    f"supervisor: warning: {c.name} (pid {c.pid}) did not end cleanly after the "
                    f"mission ({exit_reason(c.returncode)}); its part was done and is in the "
                    "record"
                )
        counters = self.result.world_counters
        if counters.get("wall_ms"):
            self.result.lockstep_steps_per_s = counters["step"] / (counters["wall_ms"] * 1e-3)
        return code


# Variables through which DDS discovers, or is told of, participants beyond this host: peer lists,
# discovery servers, and the vendor profiles that can hold either. "Localhost only" removes them.
BEYOND_HOST = (
    "ROS_STATIC_PEERS",
    "ROS_DISCOVERY_SERVER",
    "ROS_SUPER_CLIENT",
    "ROS_LOCALHOST_ONLY",
    "FASTRTPS_DEFAULT_PROFILES_FILE",
    "FASTDDS_DEFAULT_PROFILES_FILE",
    "FASTDDS_ENVIRONMENT_FILE",
    "RMW_FASTRTPS_USE_QOS_FROM_XML",
    "CYCLONEDDS_URI",
    "ZENOH_SESSION_CONFIG_URI",
    "ZENOH_CONFIG_OVERRIDE",
)


class _MissionEnvironment:
    """The variables the children inherit (and the supervisor's own participant reads at
    rclpy.init): the run's domain and discovery range, restored afterwards. Localhost only means
    it: the variables that reach beyond the host (BEYOND_HOST) are removed, and ``removed`` names
    them; with ``--network`` they stay (README, "Several machines")."""

    KEYS = ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", dds.PROFILE_ENV, *BEYOND_HOST)

    def __init__(self, domain_id: int, localhost: bool):
        self.saved = {k: os.environ.get(k) for k in self.KEYS}
        os.environ["ROS_DOMAIN_ID"] = str(domain_id)
        self.removed = []
        if localhost:
            os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
            self.removed = [k for k in BEYOND_HOST if os.environ.pop(k, None) is not None]

    def use_profile(self, rundir: str, cfg, localhost: bool, log) -> None:
        """The mission's Fast DDS profile (``dds``) for the nodes and this process, unless the
        user gave one of their own (kept with --network)."""
        if os.environ.get(dds.PROFILE_ENV):
            log(f"supervisor: using {dds.PROFILE_ENV}={os.environ[dds.PROFILE_ENV]} as given")
            return
        os.environ.update(dds.write_profile(rundir, cfg.robots, cfg.radio_steps, localhost))

    def restore(self) -> None:
        for k, v in self.saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _exit_report(group, what: str) -> str:
    dead = group.exited()
    parts = [
        f"{c.name} (pid {c.pid}) exit {c.returncode}" + (f": {c.lines[-1]}" if c.lines else "")
        for c in dead
    ]
    return f"{what}: " + "; ".join(parts)


def progress_line(step, steps, dt, rate, l2, final=False):
    sys.stderr.write(
        f"\rt = {step * dt:6.3f} s  step {step}/{steps}  {rate:7.0f} steps/s  lambda2 = {l2:.4f}  "
        " "
    )
    if final:
        sys.stderr.write("\n")
    sys.stderr.flush()
