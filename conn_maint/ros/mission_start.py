"""The starter of a mission started by ``ros2 launch`` (launch_scripts/mission.launch.py): what the
supervisor does between "every node started" and "the world steps", as a node of its own.

It waits until every node of the team has announced itself ready for this run with this
configuration (READY), then sends the start (START, latched), and stays up so that the latched
start reaches a node that reconnects; the launch file ends it with the rest when the core exits.
A node that announces another configuration, or a start-up past ``ros.startup_timeout``, ends it
with exit 1 and a line saying which nodes (the launch then shuts the mission down).

    ros2 run conn_maint mission_start --ros-args -p scenario_file:=S -p run_id:=R [-r __ns:=/team1]
"""

from __future__ import annotations

import sys
import time

from . import graph_topics as gt
from . import params, qos
from .supervisor import expected_ready

EXIT_START_FAILED = 1


class StartError(RuntimeError):
    pass


class Starter:
    """The handshake's bookkeeping, without middleware (``on_ready`` takes READY payloads)."""

    def __init__(self, cfg, run_id: str, namespace: str):
        self.want = expected_ready(cfg, namespace=namespace)
        self.run_id = run_id
        self.digest = gt.config_digest(cfg)
        self.ready: set[str] = set()
        self.foreign: dict[str, str] = {}

    def on_ready(self, data: str) -> None:
        got = gt.parse_ready(data, self.run_id)
        if got is None or got.node not in self.want:
            return  # another run's, another team's, or a stray
        if got.digest == self.digest:
            self.ready.add(got.node)
        else:
            self.foreign[got.node] = got.digest

    def done(self) -> bool:
        if self.foreign:
            raise StartError(
                "node(s) with another configuration: "
                + ", ".join(f"{n} (config {d})" for n, d in sorted(self.foreign.items()))
                + f"; ours is {self.digest}"
            )
        return self.ready >= self.want

    def missing(self) -> list[str]:
        return sorted(self.want - self.ready)


def main(argv=None) -> int:
    if any(a in ("-h", "--help") for a in (argv or sys.argv)[1:]):
        print(__doc__)
        return 0
    import rclpy
    from rclpy.node import Node
    from std_msgs.msg import String

    rclpy.init(args=argv)
    node = Node("mission_start")
    try:
        cfg = params.declare_config(node)
        run_id = params.declare_run_id(node)
        ns = node.get_namespace().rstrip("/")
        starter = Starter(cfg, run_id, ns)
        node.create_subscription(String, gt.READY, lambda m: starter.on_ready(m.data), qos.LATCHED)
        start_pub = node.create_publisher(String, gt.START, qos.LATCHED)
        t0 = time.monotonic()
        while not starter.done():
            rclpy.spin_once(node, timeout_sec=0.05)
            if time.monotonic() - t0 > cfg.ros.startup_timeout:
                raise StartError(
                    f"not ready after {cfg.ros.startup_timeout} s: {starter.missing()}"
                )
        start_pub.publish(String(data=gt.start_data(run_id)))
        print(
            f"mission_start: all {len(starter.want)} nodes ready after "
            f"{time.monotonic() - t0:.1f} s; starting run {run_id}",
            file=sys.stderr,
            flush=True,
        )
        while rclpy.ok():
            rclpy.spin_once(node, timeout_sec=0.5)
    except (StartError, params.ParameterError) as exc:
        print(f"mission_start: error: {exc}", file=sys.stderr, flush=True)
        return EXIT_START_FAILED
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
