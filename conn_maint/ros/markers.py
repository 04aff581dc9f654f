"""/viz/markers: the scene as visualization_msgs/MarkerArray (robots, radio links shaded by weight,
obstacles, formation targets; failed robots in red and without links), frame ``map``, for Foxglove
and RViz, live and from the MCAP."""

from __future__ import annotations

import numpy as np
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from ..core import graph


def _marker(header, ns: str, mid: int, kind: int, scale: float, rgba) -> Marker:
    m = Marker()
    if header is not None:
        m.header = header
    m.ns, m.id, m.type, m.action = ns, mid, kind, Marker.ADD
    m.pose.orientation.w = 1.0
    m.scale.x = m.scale.y = m.scale.z = scale
    m.color = ColorRGBA(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])
    return m


def _pts(xy) -> list[Point]:
    return [Point(x=float(x), y=float(y), z=0.0) for x, y in xy]


class Scene:
    """The scene of one mission: the obstacles never move, so their marker is built once."""

    def __init__(self, sc, cfg):
        self.sc, self.cfg = sc, cfg
        self.obstacles = _marker(
            None, "obstacles", 0, Marker.SPHERE_LIST, 0.4, (0.5, 0.5, 0.5, 0.9)
        )
        self.obstacles.points = _pts(sc.obstacles)

    def markers(self, header, p: np.ndarray, in_graph: np.ndarray | None = None) -> MarkerArray:
        """Robots (failed ones red), links shaded by weight, obstacles, formation targets."""
        in_graph = np.ones(len(p), dtype=bool) if in_graph is None else in_graph
        robots = _marker(header, "robots", 0, Marker.SPHERE_LIST, 0.8, (0.1, 0.4, 0.9, 1.0))
        robots.points = _pts(p[in_graph])
        failed = _marker(header, "failed_robots", 0, Marker.SPHERE_LIST, 0.8, (0.9, 0.1, 0.1, 1.0))
        failed.points = _pts(p[~in_graph])
        a = graph.weights(p, self.cfg.radio.range, self.cfg.sigma2) * np.outer(in_graph, in_graph)
        links = _marker(header, "links", 0, Marker.LINE_LIST, 0.12, (0.2, 0.7, 0.2, 1.0))
        for i, j in zip(*np.nonzero(np.triu(a)), strict=True):
            links.points += _pts([p[i], p[j]])
            g = 0.3 + 0.7 * float(a[i, j])
            shade = ColorRGBA(r=0.2, g=g, b=0.2, a=g)
            links.colors += [shade, shade]
        self.obstacles.header = header
        targets = _marker(
            header, "formation_targets", 0, Marker.SPHERE_LIST, 0.6, (0.9, 0.5, 0.1, 0.5)
        )
        offsets = self.sc.offsets
        targets.points = _pts(p.mean(axis=0) - offsets.mean(axis=0) + offsets)
        return MarkerArray(markers=[robots, failed, links, self.obstacles, targets])
