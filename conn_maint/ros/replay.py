"""Replay a recording onto its original topics, with its original timing and QoS.

The CDR bytes of the bag are published as they are (raw), each topic with the reliability,
durability and depth its channel recorded in ``offered_qos_profiles``. Timing follows the log times
(sim time), scaled by ``rate``; ``/clock`` is replayed like any topic, so nodes with
``use_sim_time`` follow it.
"""

from __future__ import annotations

import importlib
import time

import yaml
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..recording import bag


def message_class(typename: str):
    """``geometry_msgs/msg/PoseArray`` (or ``geometry_msgs/PoseArray``, as other tools write it)
    -> the rclpy message class; ValueError when this environment has no such message type."""
    parts = typename.split("/")
    if len(parts) not in (2, 3) or (len(parts) == 3 and parts[1] != "msg"):
        raise ValueError(f"{typename!r} is not a ROS 2 message type name")
    pkg, name = parts[0], parts[-1]
    try:
        return getattr(importlib.import_module(f"{pkg}.msg"), name)
    except (ImportError, AttributeError):
        raise ValueError(f"message type {typename!r} is not installed here") from None


def qos_from_yaml(text: str) -> QoSProfile:
    """The first profile of a channel's ``offered_qos_profiles`` (rosbag2's Jazzy string form or
    the older integer enums)."""
    prof = (yaml.safe_load(text) or [{}])[0]

    def pick(value, enum, names):
        if isinstance(value, int):
            return enum(value)
        return names.get(str(value).lower(), list(names.values())[0])

    rel = pick(
        prof.get("reliability", "reliable"),
        ReliabilityPolicy,
        {"reliable": ReliabilityPolicy.RELIABLE, "best_effort": ReliabilityPolicy.BEST_EFFORT},
    )
    dur = pick(
        prof.get("durability", "volatile"),
        DurabilityPolicy,
        {
            "volatile": DurabilityPolicy.VOLATILE,
            "transient_local": DurabilityPolicy.TRANSIENT_LOCAL,
        },
    )
    depth = int(prof.get("depth", 10)) or 10
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=rel, durability=dur
    )


def channels(path) -> tuple[dict[str, tuple[type, QoSProfile]], dict[str, str]]:
    """(topic -> (message class, QoS) of every channel the bag defines that can be published here,
    topic -> why not of the others: not CDR, or a type this environment does not have)."""
    out, skipped = {}, {}
    for topic, info in bag.channel_info(path).items():
        if info.encoding != "cdr":
            skipped[topic] = f"{info.encoding} messages, not ROS 2 CDR"
            continue
        try:
            cls = message_class(info.schema)
        except ValueError as exc:
            skipped[topic] = str(exc)
            continue
        out[topic] = (cls, qos_from_yaml(info.metadata.get("offered_qos_profiles", "")))
    return out, skipped


def _wanted_channels(path, topics, log):
    """(every publishable channel, the topics to replay); ValueError for topics the recording
    does not have, or none that can be published here."""
    chans, skipped = channels(path)
    for topic, why in sorted(skipped.items()):
        if topics is None or topic in topics:
            log(f"replay: {topic} left out: {why}")
    wanted = [t for t in chans if topics is None or t in topics]
    missing = sorted(set(topics or ()) - set(chans) - set(skipped))
    if missing:
        raise ValueError(
            f"{path}: no topic {', '.join(missing)} (it has {', '.join(sorted(chans))})"
        )
    if not wanted:
        raise ValueError(f"{path}: no topic of it can be published here")
    return chans, wanted


def _wait(done, seconds: float, spin) -> None:
    """Spin until ``done()`` or ``seconds`` have passed."""
    deadline = time.monotonic() + seconds
    while seconds and time.monotonic() < deadline and not done():
        time.sleep(0.05)
        if spin:
            spin()


def _play_once(path, wanted, pubs, rate: float, window, live) -> int:
    """One pass over the recording's messages in ``window`` (lo, hi ns, None: open), paced by
    ``rate`` (<= 0: as fast as possible); returns how many were published."""
    lo, hi = window
    t0_wall, t0_log, sent = time.monotonic(), None, 0
    for _schema, topic, t_ns, data in bag.scan_messages(path, topics=wanted):
        if (lo is not None and t_ns < lo) or (hi is not None and t_ns > hi):
            continue
        if t0_log is None:
            t0_log = t_ns
        if rate > 0:
            wait = t0_wall + (t_ns - t0_log) * 1e-9 / rate - time.monotonic()
            if wait > 0:
                time.sleep(wait)
        pubs[topic].publish(bytes(data))
        if live is not None:
            live.log(topic, data, t_ns)
        sent += 1
    return sent


def replay(
    node,
    path,
    rate: float = 1.0,
    start: float | None = None,
    end: float | None = None,
    topics=None,
    loop: bool = False,
    wait_for_subscribers: float = 0.0,
    delay: float = 0.5,
    spin=None,
    log=print,
    live=None,
) -> int:
    """Publish the bag's messages; returns how many were published. ``rate`` <= 0 means no
    pacing. Topics that cannot be published here (``channels``) are left out, each named once by
    ``log``; a recording with none that can is a ValueError. ``live`` (a live_view.LiveView) is
    handed every message published."""
    chans, wanted = _wanted_channels(path, topics, log)
    pubs = {t: node.create_publisher(chans[t][0], t, chans[t][1]) for t in wanted}
    _wait(
        lambda: not any(p.get_subscription_count() == 0 for p in pubs.values()),
        wait_for_subscribers,
        spin,
    )
    # A writer sees its reader before the reader has matched the writer; volatile samples sent in
    # between are lost to it. Settle as `ros2 bag play --delay` does.
    _wait(lambda: False, delay, spin)
    window = (
        None if start is None else int(start * 1e9),
        None if end is None else int(end * 1e9),
    )
    sent = 0
    while True:
        sent += _play_once(path, wanted, pubs, rate, window, live)
        if not loop:
            return sent
