"""Compile every compiled function of the package once, into numba's on-disk cache.

``make setup`` runs ``python -m conn_maint.warmup`` so that the first simulation or mission pays no
compilation (about a minute on this 2-core machine, once per source change). Each node also runs
the part it uses before it announces itself ready (``warm_up_robot`` etc.: loaded from the cache in
well under a second) and then freezes compilation (``core.jit.freeze``), so a mission never waits
on a compiler: a call with argument types the warm-up did not cover raises at once instead.

The warm-up drives the nodes' own computations (``roles``) with inputs made as the nodes make them
from messages (CDR bytes read back, as ``ros.messages`` reads them): read-only views, no, one and
several obstacles and neighbours, lost and arrived values, a whole tick and the final step. The
functions that take arrays from messages copy them into owned arrays (``core.jit.owned``), so each
has one signature whatever the message; the warm-up's variety is the check of that.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from .core import config, law
from .recording import cdr, wire
from .roles.radio import Radio
from .roles.robot import RobotController


def _points_as_received(points: np.ndarray) -> np.ndarray:
    """(n, 2) positions as a node reads them from a PoseArray: a view into the message's bytes."""
    return cdr.pose_array(cdr.encode_pose_array(0, "map", points))[:, :2]


def _perceived(xy, obstacles: np.ndarray):
    """(pose, obstacles) as a robot reads them from its Perception: views into the bytes."""
    m = wire.decode_perception(wire.encode_perception(0, "", 0, xy, obstacles))
    return m.pose[:2], m.obstacles[:, :2]


def _inbox(senders: list[int], lost: set[int]) -> np.ndarray:
    """An inbox's entries as a robot reads them from the relay's Inbox (a view into the bytes)."""
    e = wire.inbox_entries(len(senders))
    e["sender"] = senders
    e["arrived"] = [j not in lost for j in senders]
    e["position"][:, 0] = np.arange(len(senders)) + 1.0
    return wire.decode_inbox(wire.encode_inbox(0, "", 0, e)).entries


def warm_up_robot(cfg) -> None:
    """A robot's tick: its receiver policy on inboxes of 0, 1 and 2 neighbours (one value lost),
    then its law over a whole tick and at the final step, with 0, 1 and 3 obstacles sensed."""
    n = cfg.robots
    robot = RobotController(cfg, 0)
    inboxes = [([], set()), ([1 % n], set()), ([1 % n, (2 % n) or 1], {1 % n})]
    obstacles = [np.zeros((0, 2)), np.ones((1, 2)), np.ones((3, 2)) * [[1.0], [2.0], [3.0]]]
    robot.draw_reading(0, compile_only=True)  # the readings' draws, whatever the reading
    for (senders, lost), sensed in zip(inboxes, obstacles, strict=True):
        entries = _inbox(senders, lost)
        inbox = robot.receive(entries)
        pose, seen = _perceived(robot.row.p[0], sensed)
        for substeps in (cfg.radio_steps, 0):
            robot.tick(pose, seen, inbox, substeps)  # async: the inbox received on arrival
            robot.step(pose, seen, entries, substeps)  # lockstep: in one call at the tick


def warm_up_relay(cfg) -> None:
    """The radio's tick for the whole team at its initial placement (every robot heard)."""
    from .core import scenario

    radio = Radio(cfg)
    p = _points_as_received(scenario.generate(cfg).positions)
    got = {j: np.zeros(7) for j in range(cfg.robots)}
    radio.tick(0, p, got, list(range(cfg.robots)))


def warm_up_world(cfg) -> None:
    """The world's (and the monitor's) sensing of obstacles."""
    cand = np.zeros((1, 1), np.int64)
    pose = _points_as_received(np.zeros((1, 2)))[0]
    law.sense_obstacles(*pose, np.ones((1, 2)), 1.0, cand, 0)


def warm_up_batch(cfg) -> None:
    from .sim import batch

    batch.simulate(cfg.replace(**{"duration": 10 * cfg.dt}), [0, 1], record_runs=[0])


def main() -> int:
    t0 = time.monotonic()
    cfg = config.Config()
    for part in (warm_up_world, warm_up_relay, warm_up_robot, warm_up_batch):
        part(cfg)
    print(f"conn_maint: compiled functions ready ({time.monotonic() - t0:.1f} s)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
