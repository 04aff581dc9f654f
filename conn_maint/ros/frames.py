"""The robots as frames and trails, for RViz and Foxglove: ``tf`` (tf2_msgs/TFMessage, ``map`` ->
each robot's frame) and ``robot_<i>/trail`` (nav_msgs/Path of its last ``ros.trail_points``
positions, one per viz tick), published and recorded by the monitor at the markers' cadence.

A robot's frame is ``robot_<i>`` prefixed by the team's namespace (``team1/robot_0``), so two
teams on one domain never share a frame name. Robots carry no heading, so each frame's rotation
is the identity."""

from __future__ import annotations

from collections import deque

import numpy as np
from geometry_msgs.msg import PoseStamped, TransformStamped
from nav_msgs.msg import Path
from tf2_msgs.msg import TFMessage


def frame_id(namespace: str, i: int) -> str:
    ns = namespace.strip("/")
    return f"{ns}/robot_{i}" if ns else f"robot_{i}"


class Frames:
    """Each robot's frame name and trail over a mission."""

    def __init__(self, n_robots: int, trail_points: int, namespace: str):
        self.frames = [frame_id(namespace, i) for i in range(n_robots)]
        self.trails: list[deque] = [deque(maxlen=trail_points) for _ in range(n_robots)]

    def tf(self, header, p: np.ndarray) -> TFMessage:
        """``map`` -> robot_i at positions ``p (N, 2)``; extends every trail by this instant."""
        out = TFMessage()
        for i, (x, y) in enumerate(p.tolist()):
            t = TransformStamped()
            t.header = header
            t.child_frame_id = self.frames[i]
            t.transform.translation.x, t.transform.translation.y = x, y
            t.transform.rotation.w = 1.0
            out.transforms.append(t)
            pose = PoseStamped()
            pose.header = header
            pose.pose.position.x, pose.pose.position.y = x, y
            pose.pose.orientation.w = 1.0
            self.trails[i].append(pose)
        return out

    def trail(self, header, i: int) -> Path:
        """Robot i's trail in ``map``, oldest point first."""
        return Path(header=header, poses=list(self.trails[i]))
