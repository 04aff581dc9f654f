"""A live view without a Jazzy install: the mission's topics served over the Foxglove WebSocket
protocol (foxglove-sdk's server, as foxglove_bridge serves a ROS graph), so the Foxglove app
connects to ``ws://HOST:PORT`` and shows a running mission or a replay.

Each recorded topic is a channel of CDR messages with its ``ros2msg`` schema (the definitions the
recording holds); a message is handed to the server only when some client subscribed to its
channel, so an idle server costs one check per message. The monitor serves what it records (no
extra DDS reader: the nodes' events per tick do not change); ``conn-maint replay --foxglove``
serves what it replays. Log times are sim time, as in the recording.
"""

from __future__ import annotations

import sys

from ..recording import bag, interfaces

DEFAULT_PORT = 8765  # the Foxglove app's default for a WebSocket connection


class LiveView:
    """A Foxglove WebSocket server over ``topics`` (full name -> ``pkg/msg/Name``)."""

    def __init__(self, topics: dict[str, str], port: int = DEFAULT_PORT, host: str = "127.0.0.1"):
        import foxglove

        self.context = foxglove.Context()  # ours alone: no other sink sees these channels
        self.channels = {}
        for topic, typename in topics.items():
            schema = foxglove.Schema(
                name=typename,
                encoding="ros2msg",
                data=interfaces.msgdef(bag.TYPESTORE, typename).encode(),
            )
            self.channels[topic] = foxglove.Channel(
                topic, schema=schema, message_encoding="cdr", context=self.context
            )
        self.server = foxglove.start_server(
            name="conn_maint", host=host, port=port, context=self.context
        )
        self.url = f"ws://{host}:{self.server.port}"

    def log(self, topic: str, data: bytes, t_ns: int) -> None:
        channel = self.channels.get(topic)
        if channel is not None and channel.has_sinks():
            channel.log(bytes(data), log_time=t_ns)

    def close(self) -> None:
        self.server.stop()


def start(topics: dict[str, str], port: int, host: str, who: str) -> LiveView:
    """A LiveView on ``host``:``port`` (0: any free port); says where."""
    view = LiveView(topics, port, host)
    print(f"{who}: Foxglove live view on {view.url} ({len(topics)} topics)", file=sys.stderr)
    return view
