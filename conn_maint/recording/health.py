"""Reading the run's health topics (diagnostic_msgs/DiagnosticArray), from rclpy messages and from
bag records alike (both have the same field names). No rclpy import: the summary uses it on
recordings.

``/diagnostics``: each node, every second of sim time and at its last step, one status named after
the node whose values are its counters plus ``run_id`` and ``step``.

``world/robot_status`` (latched): the world, at the start and whenever it declares a robot failed;
one status per robot (name ``robot_<i>``); a failed one carries ``left_graph_at_step`` (the first
step it is no longer in the radio graph; it stands still from the step before) and the reason in
``message``.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import ConnMaintError

DIAGNOSTICS = "/diagnostics"
ROBOT_STATUS = "world/robot_status"  # relative to the team's namespace


class BadHealth(ConnMaintError, ValueError):
    """A health message that is not from this run or not laid out as the nodes write it."""


@dataclass(frozen=True)
class Failure:
    robot: int
    left_graph_at_step: int
    reason: str


def _values(status) -> dict[str, str]:
    return {kv.key: kv.value for kv in status.values}


def _int(text: str, what: str) -> int:
    try:
        return int(text)
    except (TypeError, ValueError):
        raise BadHealth(f"{what} = {text!r} is not an integer") from None


def counters_of(msg, run_id: str | None) -> tuple[str, int, dict[str, int]]:
    """(node name, step, counters) of a /diagnostics message from this run (``None``: from a
    recording, which holds only its run's)."""
    if len(msg.status) != 1:
        raise BadHealth(f"{len(msg.status)} statuses, expected 1")
    status = msg.status[0]
    vals = _values(status)
    if vals.pop("run_id", None) != run_id and run_id is not None:
        raise BadHealth("not from this run")
    step = _int(vals.pop("step", None), "step")
    return status.name, step, {k: _int(v, k) for k, v in vals.items()}


def failures_of(msg, n_robots: int, run_id: str | None) -> dict[int, Failure]:
    """The failed robots a /world/robot_status message of this run declares."""
    if [s.name for s in msg.status] != [f"robot_{i}" for i in range(n_robots)]:
        raise BadHealth(
            f"statuses {[s.name for s in msg.status]} are not robot_0 .. robot_{n_robots - 1}"
        )
    out = {}
    for i, status in enumerate(msg.status):
        vals = _values(status)
        if vals.get("run_id") != run_id and run_id is not None:
            raise BadHealth("not from this run")
        if "left_graph_at_step" in vals:
            out[i] = Failure(
                i, _int(vals["left_graph_at_step"], "left_graph_at_step"), status.message
            )
    return out
