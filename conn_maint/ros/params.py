"""ROS parameters declared from the configuration dataclasses.

Every dotted config key is a read-only parameter (``ros2 param get /world channel.p_fail``). With a
``scenario_file`` (the supervisor writes the resolved scenario there) the file is the run's truth:
a ``-p key:=value`` that contradicts it makes the node refuse to start, since every node of a run
must share one configuration. Without one, ``--ros-args -p key:=value`` sets keys over the built-in
defaults. All of a run's parameters are structural: changing one mid-run would break the lockstep's
equality with the batch simulator, hence read-only.
"""

from __future__ import annotations

from rcl_interfaces.msg import ParameterDescriptor

from ..core import config
from ..errors import ConnMaintError


class ParameterError(ConnMaintError, ValueError):
    """The node's parameters contradict each other or the scenario."""


def declare_config(node) -> config.Config:
    node.declare_parameter(
        "scenario_file",
        "",
        ParameterDescriptor(
            description="resolved scenario YAML of the run (empty: built-in reference scenario)",
            read_only=True,
        ),
    )
    path = node.get_parameter("scenario_file").value or None
    try:
        base = config.load(path)
    except config.ConfigError as exc:
        raise ParameterError(str(exc)) from None
    docs = {key: (unit, text) for key, _, unit, text in config.describe()}
    allowed = config.constraints()
    values = {}
    for key, value in config.flatten(base).items():
        unit, text = docs[key]
        desc = ParameterDescriptor(
            description=f"{text}{f' [{unit}]' if unit else ''}",
            read_only=True,
            dynamic_typing=True,
            additional_constraints=allowed.get(key, ""),
        )
        values[key] = node.declare_parameter(key, value, desc).value
        if path and values[key] != value:
            raise ParameterError(
                f"{key} = {values[key]!r} contradicts the scenario file {path!r} ({key} = "
                f"{value!r}); every node of a run shares one configuration"
            )
    try:
        return config.from_flat(values)
    except config.ConfigError as exc:
        raise ParameterError(str(exc)) from None


def declare_robot_id(node, cfg: config.Config) -> int:
    node.declare_parameter(
        "robot_id",
        -1,
        ParameterDescriptor(
            description="this robot's index i (0 .. robots-1); namespace /robot_<i>",
            read_only=True,
        ),
    )
    rid = node.get_parameter("robot_id").value
    if not isinstance(rid, int) or not 0 <= rid < cfg.robots:
        raise ParameterError(
            f"robot_id = {rid!r}: must be an integer in [0, {cfg.robots - 1}] "
            f"(the scenario has robots = {cfg.robots})"
        )
    return rid


def declare_run_id(node) -> str:
    node.declare_parameter(
        "run_id",
        "",
        ParameterDescriptor(
            description="the mission's id (the supervisor draws one per run): radio frames and "
            "the start "
            "signal carry it, and messages of another run are dropped",
            read_only=True,
        ),
    )
    return str(node.get_parameter("run_id").value)
