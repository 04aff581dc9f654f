"""The message endpoints of the nodes in one process: composition without a copy through DDS.

rclpy has no intra-process transport (rclcpp's), so nodes composed on one executor would still
pay a DDS publish and a take for every message they send each other, about 0.1-0.3 ms each here.
The bus serves the topics whose only publisher lives in the process inside it: a publish hands
the bytes to the process's own subscribers (after the callback that published returns, so no
callback runs inside another), and also to DDS for every other process and tool. What comes from
other processes is read by one DDS reader per topic and QoS, whatever the number of nodes here
that want it (the monitor records what the world and the relay read, from the same take).

Who publishes and who reads each topic is the topic table's (``graph_topics``); from it the bus
also knows how many DDS peers each endpoint must have matched before the mission may start
(``unmatched``). It counts every DDS publish and take per role, and every wake-up of the process
(``events``), which the nodes report in /diagnostics.
"""

from __future__ import annotations

from collections import Counter, deque

from rclpy.subscription import Subscription

from ..errors import ConnMaintError
from . import graph_topics as gt


class CompositionError(ConnMaintError, ValueError):
    """The roles of a process do not match the deployment the configuration describes."""


class Publisher:
    """A topic's publisher: DDS for the other processes, the bus for this one."""

    def __init__(self, bus: Bus, role: str, dds, key: str):
        self.bus, self.role, self.dds, self.key = bus, role, dds, key

    def publish(self, data: bytes) -> None:
        self.dds.publish(data)
        self.bus.events[self.role, "published"] += 1
        for callback in self.bus.local.get(self.key, ()):
            self.bus.queue.append((callback, data))

    @property
    def topic_name(self) -> str:
        return self.key


class _SharedReader:
    """One DDS reader of a topic in this process, its takes handed to every local subscriber."""

    def __init__(self, bus: Bus, role: str):
        self.bus, self.role = bus, role
        self.callbacks: list = []
        self.sub: Subscription | None = None

    def __call__(self, data: bytes) -> None:
        self.bus.events[self.role, "taken"] += 1
        for callback in self.callbacks:
            callback(data)


def _check_composition(roles: set[str], deployment: gt.Deployment) -> None:
    """The process holds the whole core or none of it (ros.compose_core), or one core node."""
    core_here = roles & set(gt.CORE)
    if deployment.compose_core and core_here and core_here != set(gt.CORE):
        raise CompositionError(
            "ros.compose_core is true, so world, relay and monitor run together in one process "
            f"(core_node); this one holds only {sorted(core_here)}: start them with core_node, "
            "or give every node -p ros.compose_core:=false"
        )
    if not deployment.compose_core and len(core_here) > 1:
        raise CompositionError(
            f"ros.compose_core is false, so {sorted(core_here)} each need a process of their own"
        )


class Bus:
    """The endpoints of ``roles`` (the nodes of this process) under ``deployment``."""

    def __init__(self, roles, deployment: gt.Deployment, mode: str):
        roles = list(roles)
        self.roles, self.deployment, self.mode = set(roles), deployment, mode
        _check_composition(self.roles, deployment)
        self.first_role = next(iter(roles))  # reports the process's wake-ups
        self.local: dict[str, list] = {}  # resolved topic name -> callbacks served here
        self.readers: dict[tuple[str, str], _SharedReader] = {}
        self.queue: deque = deque()
        self.events: Counter = Counter()  # (role, published | taken), and ("process", wakeups)
        self._expected: list[tuple[object, int]] = []

    def publisher(self, node, role: str, topic: gt.Topic) -> Publisher:
        dds = node.create_publisher(topic.type, topic.name, topic.qos)
        self._expected.append((dds, gt.expected_matches(topic, self.deployment, self.mode)))
        return Publisher(self, role, dds, dds.topic_name)

    def subscribe(self, node, role: str, topic: gt.Topic, callback) -> None:
        """``callback(bytes)`` for every message of ``topic`` that reaches ``role``."""
        key = node.resolve_topic_name(topic.name)
        if self.from_here(topic):
            self.local.setdefault(key, []).append(callback)
            return
        qos = gt.reader_qos(topic, role, self.mode)
        reader = self.readers.get((key, repr(qos)))
        if reader is None:
            reader = self.readers[key, repr(qos)] = _SharedReader(self, role)
            reader.sub = node.create_subscription(topic.type, topic.name, reader, qos, raw=True)
            self._expected.append((reader.sub, 1))  # its publisher (one of them: /diagnostics)
        reader.callbacks.append(callback)

    def from_here(self, topic: gt.Topic) -> bool:
        """``topic`` reaches this process's subscribers from this process's own node: nothing of
        another run or process can come on it (its content is as its publisher checked it)."""
        return topic.publisher in self.roles

    def pending(self) -> bool:
        return bool(self.queue)

    def drain(self) -> None:
        """Deliver what this process published to its own subscribers (and what that publishes)."""
        while self.queue:
            callback, data = self.queue.popleft()
            callback(data)

    def unmatched(self) -> list[tuple[object, int, int]]:
        """(endpoint, matched, expected) of every DDS endpoint still short of its peers."""
        out = []
        for endpoint, want in self._expected:
            got = (
                endpoint.get_publisher_count()
                if isinstance(endpoint, Subscription)
                else endpoint.get_subscription_count()
            )
            if got < want:
                out.append((endpoint, got, want))
        return out

    def counts(self, role: str) -> dict[str, int]:
        """The DDS events of ``role``'s node so far, and the process's wake-ups if it reports
        them (for its /diagnostics)."""
        out = {
            "dds_published": self.events[role, "published"],
            "dds_taken": self.events[role, "taken"],
        }
        if role == self.first_role:
            out["process_wakeups"] = self.events["process", "wakeups"]
        return out
