"""ROS parameters declared from the configuration dataclasses.

Every dotted config key is a read-only parameter (``ros2 param get /world channel.p_fail``); its default
comes from ``scenario_file`` (the supervisor writes the resolved scenario there), and
``--ros-args -p key:=value`` overrides it. All of a run's parameters are structural: changing one
mid-run would break the lockstep's equality with the batch simulator, hence read-only.
"""

from __future__ import annotations

from rcl_interfaces.msg import ParameterDescriptor

from ..core import config


class ParameterError(ValueError):
    """The node's parameters contradict each other or the scenario."""


def declare_config(node) -> config.Config:
    node.declare_parameter("scenario_file", "", ParameterDescriptor(
        description="resolved scenario YAML of the run (empty: built-in reference scenario)", read_only=True))
    path = node.get_parameter("scenario_file").value or None
    try:
        base = config.load(path)
    except config.ConfigError as exc:
        raise ParameterError(str(exc)) from None
    docs = {key: (unit, text) for key, _, unit, text in config.describe()}
    values = {}
    for key, value in config.flatten(base).items():
        unit, text = docs[key]
        desc = ParameterDescriptor(description=f"{text}{f' [{unit}]' if unit else ''}", read_only=True,
                                   dynamic_typing=True)
        values[key] = node.declare_parameter(key, value, desc).value
    try:
        return config.from_flat(values)
    except config.ConfigError as exc:
        raise ParameterError(str(exc)) from None


def declare_robot_id(node, cfg: config.Config) -> int:
    node.declare_parameter("robot_id", -1, ParameterDescriptor(
        description="this robot's index i (0 .. robots-1); namespace /robot_<i>", read_only=True))
    rid = node.get_parameter("robot_id").value
    if not isinstance(rid, int) or not 0 <= rid < cfg.robots:
        raise ParameterError(f"robot_id = {rid!r}: must be an integer in [0, {cfg.robots - 1}] "
                             f"(the scenario has robots = {cfg.robots})")
    return rid
