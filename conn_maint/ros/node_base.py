"""What every conn_maint node shares: configuration from parameters, the ready/start handshake, and a
``main`` that treats Ctrl-C and external shutdown as a clean exit."""

from __future__ import annotations

import sys

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from std_msgs.msg import String

from . import graph_topics, params, qos

EXIT_OK, EXIT_BAD_PARAMS, EXIT_FAILED = 0, 2, 3


class LockstepNode(Node):
    """A node that announces itself on /conn_maint/ready once each of its publishers has matched the
    subscribers it expects, and begins when /conn_maint/start arrives."""

    def __init__(self, name: str, **kwargs):
        super().__init__(name, **kwargs)
        self.cfg = params.declare_config(self)
        self.dt_ns = int(round(self.cfg.dt * 1e9))
        self.exit_code = EXIT_OK
        self._expect: list[tuple[object, int]] = []
        self._ready_pub = self.create_publisher(String, graph_topics.READY, qos.LATCHED)
        self._started = False
        self.create_subscription(String, graph_topics.START, self._on_start, qos.LATCHED)
        self.steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._ready_timer = self.create_timer(0.02, self._check_ready, clock=self.steady)

    def expect(self, publisher, subscribers: int):
        """Declare that ``publisher`` must reach ``subscribers`` matches before the run may start."""
        self._expect.append((publisher, subscribers))
        return publisher

    def _check_ready(self) -> None:
        if all(p.get_subscription_count() >= n for p, n in self._expect):
            self._ready_timer.cancel()
            self._ready_pub.publish(String(data=self.get_fully_qualified_name()))

    def _on_start(self, _msg) -> None:
        if not self._started:
            self._started = True
            self.on_start()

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


def run(node_class, args=None) -> int:
    """init, build the node, spin; Ctrl-C / external shutdown / a finished node are clean exits."""
    rclpy.init(args=args)
    node = None
    code = EXIT_OK
    try:
        try:
            node = node_class()
        except params.ParameterError as exc:
            print(f"{node_class.__name__}: refusing to start: {exc}", file=sys.stderr, flush=True)
            return EXIT_BAD_PARAMS
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else EXIT_FAILED
    finally:
        if node is not None:
            code = code or node.exit_code
            node.finish()
            node.destroy_node()
        rclpy.try_shutdown()
    return code
