"""What every conn_maint node shares: configuration from parameters, the ready/start handshake,
counted rejections published on /diagnostics, and a ``main`` that treats Ctrl-C and external
shutdown as a clean exit."""

from __future__ import annotations

import faulthandler
import os
import socket
import sys
import time
from collections import Counter

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.serialization import serialize_message
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import String

from ..core import jit
from ..processes import orphans
from ..recording import health
from . import bus, diagnostics, graph_topics, lean_spin, messages, params, qos

EXIT_OK, EXIT_BAD_PARAMS, EXIT_FAILED = 0, 2, 3
UNMATCHED_SAY_S = 10.0


class Ticks:
    """The radio ticks of a run: every M = radio.period / dt steps, from 0 to the last step (a run
    ends on a tick)."""

    def __init__(self, period: int, steps: int):
        if steps % period:
            raise params.ParameterError(
                f"the mission's {steps} steps are not a whole number of radio ticks of "
                f"{period} steps (radio.period / dt): a distributed run ends on a tick"
            )
        self.period, self.steps = period, steps

    def substeps(self, k: int) -> int:
        """Steps integrated from tick k to the next: M, or 0 at the last step."""
        return self.period if k < self.steps else 0

    def count(self) -> int:
        """Ticks in the mission, the first (step 0) and the last (the final state) included."""
        return self.steps // self.period + 1

    def due(self, k: int, every: int) -> bool:
        """True at tick k when a multiple of ``every`` steps lies in (k - M, k], at step 0 and at
        the last step: things done every so many steps happen at the tick that reaches them."""
        return k == 0 or k == self.steps or k // every != (k - self.period) // every


class LockstepNode(lean_spin.QuietEndpoints, Node):
    """A node of a mission in the role ``role`` (world, relay, monitor, robot_<i>), whose mission
    endpoints go through the process's ``bus`` (``ros.bus``). It announces itself on
    conn_maint/ready once every DDS endpoint has matched the peers it expects, and begins when
    its run's conn_maint/start arrives."""

    def __init__(self, name: str, role=None, bus_factory=None, **kwargs):
        super().__init__(name, **kwargs)
        self.cfg = params.declare_config(self)
        self.run_id = params.declare_run_id(self)
        self.role = role if isinstance(role, str) else role(self)
        self.bus = (bus_factory or own_bus)(self)
        self.dt_ns = int(round(self.cfg.dt * 1e9))
        self.steps_per_second = max(1, int(round(1.0 / self.cfg.dt)))
        self.ticks = Ticks(self.cfg.radio_steps, self.cfg.steps)
        self.exit_code = EXIT_OK
        self.rejected: Counter[str] = Counter(dict.fromkeys(messages.REJECT_REASONS, 0))
        self._ready_pub = self.create_publisher(String, graph_topics.READY, qos.LATCHED)
        self._diag_pub = self.publisher(self.topic(health.DIAGNOSTICS))
        self._started = False
        self.create_subscription(String, graph_topics.START, self._on_start, qos.LATCHED)
        self.steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._ready_timer = self.create_timer(0.02, self._check_ready, clock=self.steady)
        self._unmatched_said = time.monotonic()  # _say_what_is_unmatched: when it last spoke

    def topic(self, name: str) -> graph_topics.Topic:
        """The mission's topic ``name`` (relative, as in graph_topics)."""
        return graph_topics.by_name(self.cfg.robots)[name]

    def publisher(self, topic: graph_topics.Topic):
        """A publisher of the mission's ``topic`` (bytes in, as the record holds them)."""
        return self.bus.publisher(self, self.role, topic)

    def subscribe(self, topic: graph_topics.Topic, callback) -> None:
        """``callback(bytes)`` for each message of the mission's ``topic`` this node reads."""
        self.bus.subscribe(self, self.role, topic, callback)

    def _check_ready(self) -> None:
        waiting = self.bus.unmatched()
        if waiting:
            self._say_what_is_unmatched(waiting)
            return
        self.destroy_timer(self._ready_timer)  # off the wait set
        name, digest = self.get_fully_qualified_name(), graph_topics.config_digest(self.cfg)
        at = f"{socket.gethostname()}:{os.getpid()}"
        ready = graph_topics.ready_data(name, self.run_id, digest, at)
        self._ready_pub.publish(String(data=ready))

    def _say_what_is_unmatched(self, waiting) -> None:
        """Every UNMATCHED_SAY_S while not ready: which endpoints still wait for peers (a start-up
        that times out then says where discovery is stuck)."""
        now = time.monotonic()
        if now - self._unmatched_said < UNMATCHED_SAY_S:
            return
        self._unmatched_said = now
        shown = ", ".join(f"{e.topic_name} {got}/{want}" for e, got, want in waiting[:6])
        more = f" and {len(waiting) - 6} more" if len(waiting) > 6 else ""
        print(f"{self.get_name()}: not ready, matched/expected: {shown}{more}", flush=True)

    def _on_start(self, msg) -> None:
        if msg.data != graph_topics.start_data(self.run_id):
            self.rejected["foreign_run"] += 1
            return
        if not self._started:
            self._started = True
            self.on_start()

    def reject(self, exc: messages.BadMessage) -> None:
        self.rejected[exc.reason] += 1

    def diagnostics_msg(self, k: int, **counts: int) -> DiagnosticArray:
        """This node's counters at step k: its rejections by reason and ``counts``."""
        warn = any(self.rejected.values())
        return diagnostics.counters(
            self.role,
            k,
            self.dt_ns,
            {**counts, **{f"rejected_{r}": v for r, v in self.rejected.items()}},
            self.run_id,
            warn,
        )

    def publish_diagnostics(self, k: int, **counts: int) -> bytes:
        """Publish ``diagnostics_msg`` (with this node's DDS events) on /diagnostics; returns its
        bytes."""
        data = serialize_message(self.diagnostics_msg(k, **counts, **self.bus.counts(self.role)))
        self._diag_pub.publish(data)
        return data

    def rejected_so_far(self) -> dict[str, int] | int:
        """The reasons with rejections and their counts, or 0 (for the closing line of a node)."""
        return {r: v for r, v in self.rejected.items() if v} or 0

    def diagnostics_due(self, k: int) -> bool:
        """At the tick of each second of sim time and at the last step (the recorder waits for
        that one)."""
        return self.ticks.due(k, self.steps_per_second)

    def on_start(self) -> None:  # pragma: no cover - overridden
        pass

    def finish(self) -> None:
        """Called once before the node is destroyed (flush files, log totals)."""

    def done(self) -> None:
        """Leave spin with exit code 0 (the node's part of the run is complete)."""
        raise SystemExit(EXIT_OK)

    def fail(self, why: str) -> None:
        """Stop this node with a non-zero exit code and one clear line."""
        self.get_logger().error(why)
        self.exit_code = EXIT_FAILED
        raise SystemExit(EXIT_FAILED)


def own_bus(node) -> bus.Bus:
    """A bus for a node alone in its process."""
    return bus.Bus(
        [node.role], graph_topics.Deployment(node.cfg.ros.compose_core), node.cfg.ros.mode
    )


PARAMETERS_HELP = """
ROS parameters (--ros-args -p NAME:=VALUE), all read-only:
  scenario_file   the run's resolved scenario (YAML; empty: the built-in reference scenario);
                  a -p of a configuration key that contradicts it makes the node refuse to start
  run_id          the mission's id (the supervisor draws one per run); messages of another run
                  are dropped
  <config key>    every configuration key, e.g. channel.p_fail, ros.mode, ros.compose_core
                  (ros2 param describe <node> <key> gives its description, unit and range)
Give every node of a run the same parameters."""


# the core nodes' own note (the default composes them: core_node)
ALONE_HELP = (
    "Alone in its process it needs -p ros.compose_core:=false (by default world, relay and\n"
    "monitor run together in core_node).\n"
)


def help_requested(args, doc: str, prog: str, extra: str = "") -> bool:
    """Print the node's help (its module's description, its parameters) when ``-h`` or ``--help``
    comes before any ``--ros-args``; True if it did."""
    argv = list(sys.argv[1:] if args is None else args[1:])
    head = argv[: argv.index("--ros-args")] if "--ros-args" in argv else argv
    if not ({"-h", "--help"} & set(head)):
        return False
    print(f"usage: {prog} [-h] [--ros-args ...]\n\n{doc.strip()}\n{extra}{PARAMETERS_HELP}")
    return True


class SharedBus:
    """The one bus of a process of several nodes (``roles``), made when the first node has read
    its configuration."""

    def __init__(self, roles):
        self.roles, self.bus = list(roles), None

    def __call__(self, node) -> bus.Bus:
        if self.bus is None:
            deployment = graph_topics.Deployment(node.cfg.ros.compose_core)
            self.bus = bus.Bus(self.roles, deployment, node.cfg.ros.mode)
        return self.bus


def run(node_class, args=None) -> int:
    """``run_nodes`` of one node, on its own bus."""
    return run_nodes([node_class], args)


def run_nodes(factories, args=None, roles=None) -> int:
    """init, build a node from each of ``factories`` (with the process's bus: one for ``roles``,
    or the node's own when it is alone), spin them together on one wait set; Ctrl-C, SIGTERM,
    external shutdown and a finished node are clean exits. A node that stops (done or failed)
    stops the process, with every node in it.

    With CONN_MAINT_PROFILE=DIR the spin runs under cProfile and the stats go to DIR/<node>.prof (a
    developer's tool for finding where a lockstep step's time goes)."""
    orphans.die_with_starter()  # a supervisor killed with SIGKILL takes its nodes with it
    # Signals only request a stop, checked between callbacks (lean_spin.stop_on_signals says why).
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stopped = lean_spin.stop_on_signals()
    nodes: list = []
    code = EXIT_OK
    profiler = None
    try:
        shared = SharedBus(roles) if roles is not None else None
        try:
            for make in factories:
                nodes.append(make(bus_factory=shared) if shared else make())
        except (params.ParameterError, bus.CompositionError) as exc:
            name = getattr(make, "__name__", None) or make.func.__name__
            print(f"{name}: refusing to start: {exc}", file=sys.stderr, flush=True)
            return EXIT_BAD_PARAMS
        jit.freeze()  # each node warmed up what it calls: from here a compilation is a bug
        if os.environ.get("CONN_MAINT_PROFILE"):
            import cProfile

            profiler = cProfile.Profile(time.process_time)  # CPU time: waiting is not the cost
            profiler.enable()
        lean_spin.spin(nodes, until=stopped, bus=nodes[0].bus)
    except ExternalShutdownException:
        pass
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else EXIT_FAILED
    finally:
        if profiler is not None:
            profiler.disable()
            name = nodes[0].get_fully_qualified_name().strip("/").replace("/", "_")
            profiler.dump_stats(os.path.join(os.environ["CONN_MAINT_PROFILE"], f"{name}.prof"))
        for node in nodes:
            node.finish()  # may fail the node too (a record it cannot finalise)
            code = code or node.exit_code
        if nodes:
            _exit_if_teardown_hangs()
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


TEARDOWN_S = 3.0
EXIT_TEARDOWN_HUNG = 1  # what faulthandler exits with


def _exit_if_teardown_hangs() -> None:
    """Everything a node owns is flushed and reported by ``finish``; what remains is DDS teardown.
    That hung (deaf to SIGINT and SIGTERM) in about 1 of 30 concurrent missions while lean_spin's
    wait set still held the node's entities, and once since in a 10-robot bench, inside a call
    that held the interpreter's lock, where a Python timer never ran. The safety net is
    faulthandler's watchdog, a thread of its own outside the interpreter: after TEARDOWN_S it
    prints every thread's stack (what hung) and exits (EXIT_TEARDOWN_HUNG), so the supervisor does
    not have to SIGKILL a node whose work is done."""
    faulthandler.dump_traceback_later(TEARDOWN_S, exit=True, file=sys.stderr)
