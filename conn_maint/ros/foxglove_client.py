"""A client of the Foxglove WebSocket protocol written from the protocol's specification with
plain `websockets` (no Foxglove code), for the tests and `conn-maint bench live`: the server's
advertise, a subscribe, and the binary message frames (subprotocol foxglove.sdk.v1; MessageData =
opcode 1, uint32 subscription id, uint64 log time, payload; little endian)."""

from __future__ import annotations

import json
import struct
import time

from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

MESSAGE_DATA = 1
SUBPROTOCOL = "foxglove.sdk.v1"


class Session:
    """One connection: the channels advertised so far, and what each subscription id is."""

    def __init__(self, ws):
        self.ws = ws
        self.channels: dict[str, dict] = {}  # topic -> advertised channel
        self.subscribed: dict[int, str] = {}  # subscription id -> topic

    def subscribe(self, topics) -> None:
        fresh = [t for t in topics if t not in self.subscribed.values()]
        if not fresh:
            return
        first = len(self.subscribed)
        subs = [
            {"id": first + k, "channelId": self.channels[t]["id"]} for k, t in enumerate(fresh)
        ]
        self.subscribed.update({first + k: t for k, t in enumerate(fresh)})
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    def next(self, timeout: float):
        """(topic, log time, payload) of the next message, or None (a text frame: advertise and
        the like are taken in)."""
        frame = self.ws.recv(timeout=timeout)
        if isinstance(frame, str):
            msg = json.loads(frame)
            if msg.get("op") == "advertise":
                self.channels.update({c["topic"]: c for c in msg["channels"]})
            return None
        if frame[0] != MESSAGE_DATA:
            return None
        sub, log_time = struct.unpack_from("<IQ", frame, 1)
        return self.subscribed[sub], log_time, bytes(frame[13:])


def receive(url: str, topics: list[str], count: int, timeout: float = 60.0):
    """Subscribe to ``topics`` once advertised and collect until each has ``count`` messages:
    (topic -> [(log_time, payload)], topic -> advertised channel)."""
    got = {t: [] for t in topics}
    with connect(url, subprotocols=[SUBPROTOCOL], open_timeout=10) as ws:
        s = Session(ws)
        end = time.monotonic() + timeout
        while time.monotonic() < end and any(len(v) < count for v in got.values()):
            msg = s.next(max(0.1, end - time.monotonic()))
            if msg is not None:
                got[msg[0]].append(msg[1:])
            elif not s.subscribed and all(t in s.channels for t in topics):
                s.subscribe(topics)
    return got, s.channels


def drain(url: str, stop) -> dict:
    """Subscribe to every channel the server advertises and read until the server goes away or
    ``stop()`` is true: {"messages": n, "bytes": b} (what a Foxglove app showing everything
    costs the server)."""
    counts = {"messages": 0, "bytes": 0}
    try:
        with connect(url, subprotocols=[SUBPROTOCOL], open_timeout=10) as ws:
            s = Session(ws)
            while not stop():
                try:
                    msg = s.next(0.5)
                except TimeoutError:
                    continue
                if msg is None:
                    s.subscribe(s.channels)
                else:
                    counts["messages"] += 1
                    counts["bytes"] += len(msg[2])
    except (ConnectionClosed, OSError):
        pass
    return counts
