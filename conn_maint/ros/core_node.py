"""core: the world, the relay and the monitor as three nodes on one executor in one process (the
default, ``ros.compose_core``), as ROS users compose nodes.

What the three send each other (world/poses, world/robot_status, the perception and inbox the
monitor records, monitor/progress) stays in the process (``ros.bus``), and what the robots send
(packets, telemetry) is read from DDS once for the node that needs it and the monitor together.
Each node keeps its name, parameters and topics: ``ros2 node list`` shows world, relay and
monitor, and every topic is on DDS as well, for the robots and for tools.

    python -m conn_maint.ros.core_node --ros-args -r __ns:=/team1 -p scenario_file:=s.yaml \\
        -p run_id:=team1 -p out:=team1.mcap
"""

from __future__ import annotations

import sys

from . import graph_topics as gt
from .monitor_node import MonitorNode
from .node_base import help_requested, run_nodes
from .relay_node import RelayNode
from .world_node import WorldNode


def main(args=None) -> int:
    if help_requested(args, __doc__, "core_node"):
        return 0
    return run_nodes([WorldNode, RelayNode, MonitorNode], args, roles=gt.CORE)


if __name__ == "__main__":
    sys.exit(main())
