"""A lean spin loop for the lockstep nodes: one wait set, kept, and callbacks called directly.

rclpy's SingleThreadedExecutor rebuilds its wait set from every entity of the node and wraps each
callback in a Task on every wake-up; in a lockstep step each node wakes several times, and that
bookkeeping was most of a robot's CPU. This loop serves exactly what the nodes have: subscriptions
(message-only callbacks), timers, services (the parameter services, so ``ros2 param`` keeps
working) and guard conditions. A node with clients or waitables is refused (``rclpy.spin`` serves
those).

Signals: with rclpy's own handlers, Ctrl-C raises KeyboardInterrupt wherever Python happens to be,
for instance halfway through the recorder writing a chunk, which left a corrupt record (seen about
once in 20 interrupted missions). ``stop_on_signals`` replaces them: SIGINT and SIGTERM only set a
flag, which ``spin`` checks between wake-ups, so no callback is ever cut in two. Initialise rclpy
with ``SignalHandlerOptions.NO`` to use it.

The loop uses rclpy's private handles (``_rclpy.WaitSet``, entity ``handle``s), which are not a
stable API: on an rclpy version it was not tested with, ``spin`` warns once and serves the nodes
with rclpy's own SingleThreadedExecutor instead (slower, same behaviour).
"""

from __future__ import annotations

import importlib.metadata
import re
import signal
import sys
from pathlib import Path

from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.subscription import Subscription

WAKE_NS = 100_000_000  # how soon a stop request or a context shut down elsewhere is noticed
TESTED_RCLPY = ("7.1.6",)  # the versions whose private handles this loop was tested against
_warned = []


def rclpy_version() -> str | None:
    """The installed rclpy's version: the PyPI wheel's, or a ROS install's package.xml."""
    try:
        return importlib.metadata.version("ros-rclpy")
    except importlib.metadata.PackageNotFoundError:
        pass
    import rclpy

    for parent in Path(rclpy.__file__).resolve().parents:
        xml = parent / "share" / "rclpy" / "package.xml"
        if xml.is_file():
            m = re.search(r"<version>([^<]+)</version>", xml.read_text())
            return m.group(1) if m else None
    return None


def lean_loop_supported() -> bool:
    """True on a tested rclpy; otherwise warns (once) that the stock executor serves the nodes."""
    version = rclpy_version()
    if version in TESTED_RCLPY:
        return True
    if not _warned:
        _warned.append(version)
        print(
            f"lean_spin: rclpy {version or '(version unknown)'} is not one this loop was tested "
            f"with ({', '.join(TESTED_RCLPY)}); using rclpy's SingleThreadedExecutor",
            file=sys.stderr,
        )
    return False


def stop_on_signals(signals=(signal.SIGINT, signal.SIGTERM)):
    """Make ``signals`` request a stop instead of raising; returns ``stopped()`` (the signal number
    or 0)."""
    received = {"signum": 0}

    def on_signal(signum, _frame) -> None:
        received["signum"] = signum

    for s in signals:
        signal.signal(s, on_signal)
    return lambda: received["signum"]


class QuietEndpoints:
    """Node mixin: publishers and subscriptions without rclpy's default QoS-event handlers
    (incompatible QoS or type warnings). The executor adds each of them to its wait set on every
    wake-up; with the ~20 endpoints of a lockstep node that was most of a step's CPU. Our QoS all
    come from qos.py, so our own endpoints always match."""

    def create_publisher(self, *args, event_callbacks=None, **kwargs):
        return super().create_publisher(
            *args,
            event_callbacks=event_callbacks
            or PublisherEventCallbacks(use_default_callbacks=False),
            **kwargs,
        )

    def create_subscription(self, *args, event_callbacks=None, **kwargs):
        return super().create_subscription(
            *args,
            event_callbacks=event_callbacks
            or SubscriptionEventCallbacks(use_default_callbacks=False),
            **kwargs,
        )


def spin(nodes, until=None) -> None:
    """Serve ``nodes`` (one node or several, of one context, on one wait set) until ``until()`` is
    true (then return) or their context shuts down (then raise ExternalShutdownException)."""
    nodes = list(nodes) if isinstance(nodes, list | tuple) else [nodes]
    if not lean_loop_supported():
        _stock_spin(nodes, until)
        return
    for node in nodes:
        if list(node.clients) or list(node.waitables):
            raise ValueError(
                f"{node.get_name()}: lean_spin serves no clients or waitables; use rclpy.spin"
            )
    ctx = nodes[0].context
    entities = wait_set = subs = timers = services = guards = None
    try:
        while ctx.ok():
            if until is not None and until():
                return
            now = tuple(
                tuple(e for node in nodes for e in getattr(node, kind))
                for kind in ("subscriptions", "timers", "services", "guards")
            )
            if now != entities:  # entities were added (or removed): a new wait set
                entities = now
                subs, timers, services, guards = now
                for sub in subs:
                    if sub._callback_type is not Subscription.CallbackType.MessageOnly:
                        raise ValueError(
                            f"{sub.topic_name}: lean_spin calls message-only callbacks"
                        )
                wait_set = _rclpy.WaitSet(
                    len(subs), len(guards), len(timers), 0, len(services), 0, ctx.handle
                )
            wait_set.clear_entities()
            for sub in subs:
                wait_set.add_subscription(sub.handle)
            for srv in services:
                wait_set.add_service(srv.handle)
            for tmr in timers:
                wait_set.add_timer(tmr.handle)
            for gc in guards:
                wait_set.add_guard_condition(gc.handle)
            _serve(wait_set, ctx, subs, timers, services, guards)
        raise ExternalShutdownException()
    finally:
        # Hold no entity past the loop: the node is destroyed next, as after rclpy.spin.
        if wait_set is not None:
            wait_set.clear_entities()
        wait_set = entities = subs = timers = services = guards = None


def _stock_spin(nodes, until) -> None:
    """``spin`` on rclpy's own executor: the same contract (return when ``until()``, raise
    ExternalShutdownException when the context shuts down)."""
    ctx = nodes[0].context
    executor = SingleThreadedExecutor(context=ctx)
    for node in nodes:
        executor.add_node(node)
    try:
        while ctx.ok():
            if until is not None and until():
                return
            executor.spin_once(timeout_sec=WAKE_NS * 1e-9)
        raise ExternalShutdownException()
    finally:
        for node in nodes:
            executor.remove_node(node)


def _serve(wait_set, ctx, subs, timers, services, guards) -> None:
    """One wake-up: wait, then call what is ready (timers, subscriptions, services, guard
    conditions)."""
    wait_set.wait(WAKE_NS)
    if not ctx.ok():
        return
    ready = wait_set.get_ready_entities("timer")
    for tmr in timers:
        if tmr.handle.pointer in ready and tmr.handle.is_timer_ready():
            tmr.handle.call_timer()
            tmr.callback()
    ready = wait_set.get_ready_entities("subscription")
    for sub in subs:
        if sub.handle.pointer in ready:
            got = sub.handle.take_message(sub.msg_type, sub.raw)
            if got is not None:
                sub.callback(got[0])
    ready = wait_set.get_ready_entities("service")
    for srv in services:
        if srv.handle.pointer in ready:
            request, header = srv.handle.service_take_request(srv.srv_type.Request)
            if header is not None:
                srv.send_response(srv.callback(request, srv.srv_type.Response()), header)
    ready = wait_set.get_ready_entities("guard_condition")
    for gc in guards:
        if gc.handle.pointer in ready and gc.callback is not None:
            gc.callback()
