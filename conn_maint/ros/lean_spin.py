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
import time
from pathlib import Path

from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.subscription import Subscription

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
    come from qos.py, so our own endpoints always match. It also counts the changes to the node's
    waitable entities (``lean_generation``), so ``spin`` rebuilds its wait set only then."""

    lean_generation = 0

    def _changed(self, entity):
        self.lean_generation += 1
        return entity

    def create_publisher(self, *args, event_callbacks=None, **kwargs):
        return super().create_publisher(
            *args,
            event_callbacks=event_callbacks
            or PublisherEventCallbacks(use_default_callbacks=False),
            **kwargs,
        )

    def create_subscription(self, *args, event_callbacks=None, **kwargs):
        return self._changed(
            super().create_subscription(
                *args,
                event_callbacks=event_callbacks
                or SubscriptionEventCallbacks(use_default_callbacks=False),
                **kwargs,
            )
        )

    def create_timer(self, *args, **kwargs):
        return self._changed(super().create_timer(*args, **kwargs))

    def create_service(self, *args, **kwargs):
        return self._changed(super().create_service(*args, **kwargs))

    def create_guard_condition(self, *args, **kwargs):
        return self._changed(super().create_guard_condition(*args, **kwargs))

    def destroy_subscription(self, entity):
        return self._changed(super().destroy_subscription(entity))

    def destroy_timer(self, entity):
        return self._changed(super().destroy_timer(entity))

    def destroy_service(self, entity):
        return self._changed(super().destroy_service(entity))

    def destroy_guard_condition(self, entity):
        return self._changed(super().destroy_guard_condition(entity))


SERVICES_EVERY_NS = 20_000_000  # services (ros2 param) join the wait set at most this often


class _Entities:
    """What the nodes have to wait on, gathered once per change (``lean_generation``)."""

    def __init__(self, nodes, ctx):
        self.generation = _generation(nodes)
        self.subs = [e for node in nodes for e in node.subscriptions]
        self.timers = [e for node in nodes for e in node.timers]
        self.services = [e for node in nodes for e in node.services]
        self.guards = [e for node in nodes for e in node.guards]
        for sub in self.subs:
            if sub._callback_type is not Subscription.CallbackType.MessageOnly:
                raise ValueError(f"{sub.topic_name}: lean_spin calls message-only callbacks")
        self.wait_set = _rclpy.WaitSet(
            len(self.subs),
            len(self.guards),
            len(self.timers),
            0,
            len(self.services),
            0,
            ctx.handle,
        )

    def fill(self, with_services: bool) -> None:
        ws = self.wait_set
        ws.clear_entities()
        for sub in self.subs:
            ws.add_subscription(sub.handle)
        for tmr in self.timers:
            ws.add_timer(tmr.handle)
        for gc in self.guards:
            ws.add_guard_condition(gc.handle)
        if with_services:
            for srv in self.services:
                ws.add_service(srv.handle)


def _generation(nodes) -> int:
    return sum(node.lean_generation for node in nodes)


def spin(nodes, until=None, bus=None) -> None:
    """Serve ``nodes`` (one node or several, of one context, on one wait set) until ``until()`` is
    true (then return) or their context shuts down (then raise ExternalShutdownException).
    ``bus`` (``ros.bus``): what the nodes publish to each other in this process is delivered
    between wake-ups, and each wake-up is counted. Services (the parameter services, for ``ros2
    param``) are waited on every SERVICES_EVERY_NS at most: a request waits that long at worst,
    and a lockstep wake-up does not pay for them."""
    nodes = list(nodes) if isinstance(nodes, list | tuple) else [nodes]
    if not lean_loop_supported():
        _stock_spin(nodes, until, bus)
        return
    for node in nodes:
        if list(node.clients) or list(node.waitables):
            raise ValueError(
                f"{node.get_name()}: lean_spin serves no clients or waitables; use rclpy.spin"
            )
    ctx = nodes[0].context
    entities = None
    services_at = 0
    try:
        while ctx.ok():
            if until is not None and until():
                return
            if entities is None or entities.generation != _generation(nodes):
                entities = _Entities(nodes, ctx)  # entities were added or removed
            now = time.monotonic_ns()
            with_services = now >= services_at
            if with_services:
                services_at = now + SERVICES_EVERY_NS
            entities.fill(with_services)
            busy = bus is not None and bus.pending()
            _serve(entities, with_services, SERVICES_EVERY_NS if not busy else 0, bus)
        raise ExternalShutdownException()
    finally:
        # Hold no entity past the loop: the node is destroyed next, as after rclpy.spin.
        if entities is not None:
            entities.wait_set.clear_entities()
        entities = None


def _stock_spin(nodes, until, bus) -> None:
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
            busy = bus is not None and bus.pending()
            executor.spin_once(timeout_sec=0.0 if busy else SERVICES_EVERY_NS * 1e-9)
            if bus is not None:
                bus.drain()
        raise ExternalShutdownException()
    finally:
        for node in nodes:
            executor.remove_node(node)


def _serve(entities: _Entities, with_services: bool, timeout_ns: int, bus) -> None:
    """One wake-up: wait, then call what is ready (timers, subscriptions: every message each
    holds, services, guard conditions), then what the bus has for this process."""
    ws = entities.wait_set
    ws.wait(timeout_ns)
    if bus is not None:
        bus.events["process", "wakeups"] += 1
    ready = ws.get_ready_entities("timer")
    if ready:
        for tmr in entities.timers:
            if tmr.handle.pointer in ready and tmr.handle.is_timer_ready():
                tmr.handle.call_timer()
                tmr.callback()
    ready = ws.get_ready_entities("subscription")
    if ready:
        for sub in entities.subs:
            if sub.handle.pointer in ready:
                _take_all(sub)
    if with_services:
        ready = ws.get_ready_entities("service")
        for srv in entities.services:
            if srv.handle.pointer in ready:
                request, header = srv.handle.service_take_request(srv.srv_type.Request)
                if header is not None:
                    srv.send_response(srv.callback(request, srv.srv_type.Response()), header)
    ready = ws.get_ready_entities("guard_condition")
    if ready:
        for gc in entities.guards:
            if gc.handle.pointer in ready and gc.callback is not None:
                gc.callback()
    if bus is not None:
        bus.drain()


def _take_all(sub) -> None:
    """Every message the subscription holds, in one pass: a reader woken once for several
    messages takes them together (a wake-up costs more than a take)."""
    while True:
        got = sub.handle.take_message(sub.msg_type, sub.raw)
        if got is None:
            return
        sub.callback(got[0])
