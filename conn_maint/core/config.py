"""Scenario configuration: frozen dataclasses grouped by concern.

Every field carries its unit, its allowed range and a one-line description in its
metadata; ``validate`` checks all of them and the cross-field stability conditions.
Loading rejects unknown keys, wrong types and non-finite numbers with a message
that names the dotted key, the value and what is allowed.
"""

from __future__ import annotations

import dataclasses
import difflib
import json
import math
import os
import re
import stat
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import yaml

from ..errors import ConnMaintError


class ConfigError(ConnMaintError, ValueError):
    """A configuration value is missing, unknown, of the wrong type or out of range."""


QUOTE_LIMIT = 40  # characters of a bad value quoted in a message (messages stay one short line)


def quote(value: Any) -> str:
    """repr(value), cut to QUOTE_LIMIT characters, for error messages about input of any size."""
    text = repr(value)
    return text if len(text) <= QUOTE_LIMIT else text[: QUOTE_LIMIT - 3] + "..."


def _f(
    default,
    help,
    lo=None,
    hi=None,
    unit="",
    lo_open=False,
    hi_open=False,
    choices=None,
    special=None,
):
    """A dataclass field with its documentation and allowed range in metadata.

    ``special`` maps words to the non-finite float they stand for ({"none": inf} for a cap that may
    be switched off, {"auto": nan} for a value derived elsewhere); the first word is how it is
    written.
    """
    meta = dict(
        help=help,
        lo=lo,
        hi=hi,
        unit=unit,
        lo_open=lo_open,
        hi_open=hi_open,
        choices=choices,
        special=special or {},
    )
    return field(default=default, metadata=meta)


NO_CAP = {"none": math.inf, "inf": math.inf, ".inf": math.inf}


@dataclass(frozen=True)
class RadioConfig:
    range: float = _f(16.0, "communication range R", lo=0.0, lo_open=True, unit="m")
    delta: float = _f(
        0.2,
        "edge weight at the range edge, a_ij(R) = delta",
        lo=0.0,
        hi=1.0,
        lo_open=True,
        hi_open=True,
    )
    period: float = _f(
        0.0,
        "time between radio ticks, a multiple of dt (0: every dt); between ticks "
        "each robot holds its neighbours' values",
        lo=0.0,
        unit="s",
    )


@dataclass(frozen=True)
class ChannelConfig:
    p_fail: float = _f(0.0, "probability that a transmitted nu value is lost", lo=0.0, hi=1.0)
    noise_var: float = _f(
        0.0, "variance eta of the additive Gaussian noise on nu", lo=0.0, unit="1"
    )
    scope: str = _f(
        "sender",
        "sender: one draw per sender and step (the paper); link: one per receiver too",
        choices=("sender", "link"),
    )
    loss: str = _f(
        "bernoulli",
        "how nu values are lost: bernoulli = with probability p_fail each (the paper); distance = "
        "p_fail rising to 1 with distance (logistic around loss_mid * R); burst = Gilbert-Elliott "
        "bursts of mean length burst_length with a lost share of p_fail",
        choices=("bernoulli", "distance", "burst"),
    )
    loss_mid: float = _f(
        0.8, "distance loss: half-way between p_fail and 1 at this fraction of R", lo=0.0
    )
    loss_width: float = _f(
        0.05, "distance loss: width of the logistic curve, a fraction of R", lo=0.0, lo_open=True
    )
    burst_length: float = _f(
        5.0, "burst loss: mean length of a burst of losses", lo=1.0, unit="radio ticks"
    )
    delay: int = _f(
        0,
        "packets reach their receivers this many radio ticks late (at most, with uniform)",
        lo=0,
        hi=1000,
        unit="radio ticks",
    )
    delay_mode: str = _f(
        "fixed",
        "fixed: every packet is delay ticks late; uniform: each 0..delay, independently",
        choices=("fixed", "uniform"),
    )


@dataclass(frozen=True)
class ReceiverConfig:
    policy: str = _f(
        "paper",
        "what a receiver makes of a lost nu: paper = upsilon* plus the link's "
        "noise (seed eq. 20), hold = last value received, drop = leave the link out, "
        "lqe = per-link Kalman filter",
        choices=("paper", "hold", "drop", "lqe"),
    )
    default_value: float = _f(
        1.0,
        "upsilon*, the value assumed for a lost nu (policy paper; hold before anything arrived)",
    )
    estimator_input: str = _f(
        "received",
        "where the corrupted nu enters (the reading of the failure model): received = the "
        "neighbours' values as the policy made them, in the estimator, u^c's gradient and a_bar "
        "(ours); clean = only in u^c's gradient and a_bar (the paper's block diagram); own = as "
        "received, and each agent's own consensus inputs take its nu as corrupted (eq. 17's "
        "'estimate made by agent i'); gradient_noise = Fig. 2 to the letter: the failure's "
        "upsilon* only in u^c's gradient and a_bar, the noise (eta) added to the gradient's "
        "output, not to nu",
        choices=("received", "clean", "own", "gradient_noise"),
    )
    lqe_model: str = _f(
        "random_walk",
        "process model of a neighbour's nu (policy lqe)",
        choices=("random_walk", "constant_velocity"),
    )
    lqe_q: float = _f(
        100.0,
        "process noise intensity of the lqe model (variance per second of nu, "
        "random walk; of its rate per second, constant velocity)",
        lo=0.0,
    )
    lqe_r: float = _f(
        math.nan,
        "measurement noise variance of the lqe filter (auto: the channel's eta)",
        lo=0.0,
        special={"auto": math.nan},
    )
    lqe_v0: float = _f(
        100.0, "initial variance of the rate of nu (lqe constant velocity)", lo=0.0, unit="1/s^2"
    )


@dataclass(frozen=True)
class EstimatorConfig:
    k1: float = _f(
        60.0,
        "gain on the average of nu (the mean mode decays while k1 > k2*lambda2)",
        lo=0.0,
        lo_open=True,
        unit="1/s",
    )
    k2: float = _f(4.0, "gain on the Laplacian term of nu", lo=0.0, lo_open=True, unit="1/s")
    k3: float = _f(
        60.0,
        "gain on the normalisation of nu (the equilibrium exists while k3 > k2*lambda2)",
        lo=0.0,
        lo_open=True,
        unit="1/s",
    )
    gamma: float = _f(
        300.0,
        "PI consensus: rate at which z tracks its local input",
        lo=0.0,
        lo_open=True,
        unit="1/s",
    )
    kp: float = _f(30.0, "PI consensus: proportional gain K_P", lo=0.0, unit="1/s")
    ki: float = _f(60.0, "PI consensus: integral gain K_I", lo=0.0, unit="1/s")
    nu_init: float = _f(
        1.0, "initial nu_i drawn uniformly from [-nu_init, nu_init]", lo=0.0, lo_open=True
    )
    init: str = _f(
        "own",
        "initial z: own = each robot's own (nu_i, nu_i^2); common = one z for all, "
        "every estimate starting at lambda_init (the paper's trace)",
        choices=("own", "common"),
    )
    lambda_init: float = _f(
        10.17, "the robots' first estimate with init common (the paper: 10.17)"
    )


@dataclass(frozen=True)
class ControlConfig:
    lowpass: bool = _f(
        True, "true: u^c passes through b/(s+b) (the paper's 'typically-real' agents)"
    )
    lowpass_bandwidth: float = _f(
        10.0, "corner b of the first-order low-pass filter", lo=0.0, lo_open=True, unit="rad/s"
    )
    lowpass_discretisation: str = _f(
        "zoh",
        "how the filter is stepped: zoh = exact zero-order hold, 1 - e^(-b dt) (ours); euler = "
        "forward Euler, b dt (the paper does not say)",
        choices=("zoh", "euler"),
    )
    kappa: float = _f(10.0, "gain of the connectivity potential coth(lambda2 - epsilon)", lo=0.0)
    epsilon: float = _f(0.2, "connectivity threshold epsilon", lo=0.0, lo_open=True)
    gain_cap: float = _f(
        100.0, "cap on csch^2(lambda2_i - epsilon) (none: the paper's law)", lo=1.0, special=NO_CAP
    )
    uc_max: float = _f(
        50.0,
        "cap on the norm of u^c (none: the paper's law)",
        lo=0.0,
        lo_open=True,
        unit="m/s",
        special=NO_CAP,
    )
    below_epsilon: str = _f(
        "even",
        "gain when the estimate is below epsilon: even = csch^2 as is "
        "(weakens, the paper's law); saturate = hold the capped gain",
        choices=("even", "saturate"),
    )
    bias_k: float = _f(
        2.0,
        "k > 1 of the formation bias: lambda_hat = max(lambda2_i, k*epsilon)",
        lo=1.0,
        lo_open=True,
    )
    u_max: float = _f(
        20.0, "saturation of the desired behaviour u^d", lo=0.0, lo_open=True, unit="m/s"
    )


@dataclass(frozen=True)
class FormationConfig:
    radius: float = _f(
        8.0, "circumradius of the regular N-gon formation", lo=0.0, lo_open=True, unit="m"
    )
    gain: float = _f(
        1.0, "gain on the formation behaviour u^f = -L* p + b (the paper: 1)", lo=0.0, unit="1/s"
    )


@dataclass(frozen=True)
class MigrationConfig:
    vx: float = _f(8.0, "common reference velocity, x component", unit="m/s")
    vy: float = _f(0.0, "common reference velocity, y component", unit="m/s")


@dataclass(frozen=True)
class ObstaclesConfig:
    count: int = _f(150, "number of random point obstacles", lo=0, hi=1_000_000)
    x_min: float = _f(8.0, "obstacle region, lower x", unit="m")
    x_max: float = _f(32.0, "obstacle region, upper x", unit="m")
    y_min: float = _f(-12.0, "obstacle region, lower y", unit="m")
    y_max: float = _f(12.0, "obstacle region, upper y", unit="m")
    sensing_radius: float = _f(
        2.0, "robots sense (and avoid) obstacles closer than this", lo=0.0, lo_open=True, unit="m"
    )
    gain: float = _f(10.0, "peak repulsion of one obstacle", lo=0.0, unit="m/s")


@dataclass(frozen=True)
class InitConfig:
    spread: float = _f(
        8.0,
        "initial positions uniform in a square of this side around the origin",
        lo=0.0,
        lo_open=True,
        unit="m",
    )
    max_tries: int = _f(
        1000, "draws allowed to find a connected initial placement", lo=1, hi=1_000_000
    )


@dataclass(frozen=True)
class RosConfig:
    step_timeout: float = _f(
        30.0,
        "hang guard: abort when a step waits longer than this (wall clock) with no robot "
        "answering, or the recorder not catching up; a slow node is waited for up to here",
        lo=0.0,
        lo_open=True,
        unit="s",
    )
    robot_timeout: float = _f(
        20.0,
        "hang guard: a robot whose path is this late (wall clock) while the others answered is "
        "declared failed, though its process lives (one that ended is declared at once: the "
        "supervisor reports it); it stops where it is and leaves the radio graph",
        lo=0.0,
        lo_open=True,
        unit="s",
    )
    startup_timeout: float = _f(
        60.0,
        "give up when the nodes are not all discovered and ready by then",
        lo=0.0,
        lo_open=True,
        unit="s",
    )
    viz_every: int = _f(
        50, "publish viz/markers, tf and the robots' trails every this many steps", lo=1
    )
    trail_points: int = _f(
        200,
        "points of each robot's trail (robot_<i>/trail, nav_msgs/Path), one per viz tick",
        lo=1,
    )
    mode: str = _f(
        "lockstep",
        "what releases a radio tick: lockstep (as fast as the slowest node, equal to the batch "
        "simulator), realtime (lockstep paced by the wall clock: sim time = wall time) or async "
        "(each node on its own wall-clock timer with the latest values it has, as a deployed "
        "team runs)",
        choices=("lockstep", "realtime", "async"),
    )
    late_tolerance: float = _f(
        0.001,
        "realtime and async: a tick released more than this after its wall-clock deadline "
        "counts as late",
        lo=0.0,
        unit="s",
    )
    compose_core: bool = _f(
        True,
        "run world, relay and monitor as three nodes on one executor in one process (as ROS "
        "users compose nodes: what they send each other stays in the process); false: a process "
        "each",
    )
    sense_margin: float = _f(
        1.0,
        "with a radio period above dt, the world sends each robot the obstacles within "
        "sensing_radius plus this at each tick; a robot that moves farther within one tick "
        "counts it (sensing_exceeded in /diagnostics) since it may then miss an obstacle",
        lo=0.0,
        unit="m",
    )


@dataclass(frozen=True)
class Config:
    robots: int = _f(5, "number of robots N", lo=2, hi=1000)
    seed: int = _f(0, "root random seed of the run", lo=0, hi=2**63 - 1)
    duration: float = _f(5.0, "mission length T", lo=0.0, lo_open=True, hi=1e6, unit="s")
    dt: float = _f(
        1e-3, "integration step (forward Euler)", lo=0.0, lo_open=True, hi=1.0, unit="s"
    )
    radio: RadioConfig = field(default_factory=RadioConfig)
    channel: ChannelConfig = field(default_factory=ChannelConfig)
    receiver: ReceiverConfig = field(default_factory=ReceiverConfig)
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)
    control: ControlConfig = field(default_factory=ControlConfig)
    formation: FormationConfig = field(default_factory=FormationConfig)
    migration: MigrationConfig = field(default_factory=MigrationConfig)
    obstacles: ObstaclesConfig = field(default_factory=ObstaclesConfig)
    init: InitConfig = field(default_factory=InitConfig)
    ros: RosConfig = field(default_factory=RosConfig)

    @property
    def steps(self) -> int:
        """Number of integration steps, round(duration / dt)."""
        return max(1, int(round(self.duration / self.dt)))

    @property
    def radio_steps(self) -> int:
        """M, the integration steps per radio tick (1: the radio ticks every dt)."""
        return max(1, int(round(self.radio.period / self.dt)))

    @property
    def radio_tick(self) -> float:
        """[s] time between two radio ticks, M dt."""
        return self.radio_steps * self.dt

    @property
    def sigma2(self) -> float:
        """sigma^2 = R^2 / (2 ln(1/Delta)), so that a_ij(R) = Delta."""
        return self.radio.range**2 / (2.0 * math.log(1.0 / self.radio.delta))

    def validate(self) -> Config:
        _validate_fields(self, "")
        _validate_cross(self)
        return self

    def warnings(self) -> list[str]:
        """Conditions that depend on the graph (lambda2, lambda_max) and may fail during a run: the
        regime near them is worth studying, so they are warnings with the numbers, not errors."""
        return _stability_warnings(self)

    def to_dict(self) -> dict:
        """Plain nested data; special values are written as their words (none, auto)."""
        return _words(self)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)

    def replace(self, **changes: Any) -> Config:
        """A copy with dotted keys changed, validated: ``cfg.replace(**{"channel.p_fail":
        0.3})``."""
        return from_dict(_set_dotted(self.to_dict(), changes)).validate()


def _special_word(meta, value) -> str | None:
    """The word a special (non-finite) value is written as, or None."""
    for word, v in meta.get("special", {}).items():
        if isinstance(value, float) and (v == value or (math.isnan(v) and math.isnan(value))):
            return word
    return None


def _words(obj) -> dict:
    out = {}
    for f in fields(obj):
        value = getattr(obj, f.name)
        if dataclasses.is_dataclass(value):
            out[f.name] = _words(value)
        else:
            word = _special_word(f.metadata, value)
            out[f.name] = value if word is None else word
    return out


# --- validation
# ---------------------------------------------------------------------------------------


def _describe_range(meta) -> str:
    lo, hi = meta["lo"], meta["hi"]
    if lo is not None and hi is not None:
        text = f"{'(' if meta['lo_open'] else '['}{lo}, {hi}{')' if meta['hi_open'] else ']'}"
    elif lo is not None:
        text = f"{'>' if meta['lo_open'] else '>='} {lo}"
    else:
        text = f"{'<' if meta['hi_open'] else '<='} {hi}"
    words = list(meta.get("special", {}))
    return f"{text} or {words[0]}" if words else text


def _out_of_range(meta, value) -> bool:
    lo, hi = meta.get("lo"), meta.get("hi")
    below = lo is not None and (value < lo or (meta["lo_open"] and value == lo))
    above = hi is not None and (value > hi or (meta["hi_open"] and value == hi))
    return below or above


def _validate_fields(obj, prefix: str) -> None:
    for f in fields(obj):
        key = prefix + f.name
        value = getattr(obj, f.name)
        if dataclasses.is_dataclass(value):
            _validate_fields(value, key + ".")
            continue
        meta = f.metadata
        if isinstance(value, float) and not math.isfinite(value):
            if _special_word(meta, value) is not None:
                continue
            raise ConfigError(f"{key} = {value}: must be a finite number")
        if meta.get("choices") and value not in meta["choices"]:
            raise ConfigError(
                f"{key} = {quote(value)}: must be one of {', '.join(meta['choices'])}"
            )
        if _out_of_range(meta, value):
            # a unit in brackets, as in the parameter descriptions ("1": dimensionless, none)
            unit = f" [{meta['unit']}]" if meta.get("unit") not in (None, "", "1") else ""
            raise ConfigError(f"{key} = {value}: must be {_describe_range(meta)}{unit}")


def _rates(cfg: Config) -> tuple[float, float]:
    """(fastest estimator rate with no neighbour, fastest rate on any graph of N robots) [1/s].

    Weights are <= 1, so lambda_max(L) <= N for every graph of N robots (L is dominated by the
    complete graph's): the consensus modes decay at most at gamma + K_P N, the nu modes at about
    k1 + k2 N + 2 k3. With no neighbour, gamma and k1 + 2 k3 remain."""
    e, n = cfg.estimator, cfg.robots
    alone = max(e.gamma, e.k1 + 2.0 * e.k3)
    worst = max(e.gamma + e.kp * n, e.k1 + e.k2 * n + 2.0 * e.k3)
    return alone, worst


MAX_STEPS = 10**9  # a mission's steps: 10^9 already take the better part of an hour per run


def _validate_cross(cfg: Config) -> None:
    ros = cfg.ros
    # A hung robot must be found before the whole step is abandoned.
    if not ros.robot_timeout < ros.step_timeout:
        raise ConfigError(
            f"ros.robot_timeout = {ros.robot_timeout}: must be below ros.step_timeout = "
            f"{ros.step_timeout}"
        )
    # Forward Euler is stable below dt*rate = 2; we ask for < 1 so the slower modes stay accurate.
    # Unstable with no neighbour at all is meaningless arithmetic: an error. On a dense graph: a
    # warning.
    alone, _ = _rates(cfg)
    if cfg.dt * alone >= 1.0:
        raise ConfigError(
            f"dt = {cfg.dt}: too large for the estimator gains, dt*max(gamma, k1 + 2*k3) = "
            f"{cfg.dt * alone:.3g} must be < 1 (forward Euler)"
        )
    if cfg.dt >= cfg.duration:
        raise ConfigError(f"dt = {cfg.dt}: must be smaller than duration = {cfg.duration}")
    if cfg.duration / cfg.dt > MAX_STEPS:
        raise ConfigError(
            f"duration / dt = {cfg.duration / cfg.dt:.3g} steps (duration {cfg.duration} s, dt "
            f"{cfg.dt} s): more than {MAX_STEPS:.0e}; give a larger dt or a shorter duration"
        )
    _validate_radio_period(cfg)
    c = cfg.control
    if c.below_epsilon == "saturate" and not math.isfinite(c.gain_cap):
        raise ConfigError(
            "control.below_epsilon = 'saturate': holds the capped gain, so control.gain_cap must "
            "be finite (it is none)"
        )
    _validate_reading(cfg)
    ob = cfg.obstacles
    if ob.count > 0 and (ob.x_max <= ob.x_min or ob.y_max <= ob.y_min):
        raise ConfigError(
            f"obstacles region [{ob.x_min}, {ob.x_max}] x [{ob.y_min}, {ob.y_max}]: "
            "x_max must exceed x_min and y_max exceed y_min"
        )


def _validate_reading(cfg: Config) -> None:
    """Reading own needs one corrupted nu per agent and tick: the paper's channel."""
    ch = cfg.channel
    if cfg.receiver.estimator_input == "own" and (
        ch.scope != "sender" or ch.loss != "bernoulli" or ch.delay != 0
    ):
        raise ConfigError(
            "receiver.estimator_input = 'own' takes one corrupted nu per agent and tick (eq. 17): "
            f"it needs channel.scope = sender, loss = bernoulli and delay = 0 (got {ch.scope}, "
            f"{ch.loss}, {ch.delay})"
        )


def _validate_radio_period(cfg: Config) -> None:
    period = cfg.radio.period
    if period == 0.0:
        return
    m = period / cfg.dt
    if m < 1.0 - 1e-9 or abs(m - round(m)) > 1e-6 * max(1.0, m):
        raise ConfigError(
            f"radio.period = {period}: must be 0 or a whole multiple of dt = {cfg.dt} (got "
            f"{m:.6g} steps)"
        )
    if period > cfg.duration:
        raise ConfigError(f"radio.period = {period}: longer than duration = {cfg.duration}")


def _stability_warnings(cfg: Config) -> list[str]:
    e, n = cfg.estimator, cfg.robots
    out = []
    if e.k3 <= e.k2 * n:
        out.append(
            f"estimator.k3 = {e.k3} <= k2*robots = {e.k2 * n:g}: the estimator's equilibrium "
            f"exists only while lambda2 < k3/k2 = {e.k3 / e.k2:.3g} (lambda2 <= N)"
        )
    if e.k1 <= e.k2 * n:
        out.append(
            f"estimator.k1 = {e.k1} <= k2*robots = {e.k2 * n:g}: the mean mode of nu decays only "
            f"while lambda2 < k1/k2 = {e.k1 / e.k2:.3g}"
        )
    _, worst = _rates(cfg)
    if cfg.dt * worst >= 1.0:
        out.append(
            f"dt = {cfg.dt}: dt*max(gamma + kp*robots, k1 + k2*robots + 2*k3) = "
            f"{cfg.dt * worst:.3g} >= 1: forward Euler may lose accuracy or stability on a dense "
            "graph (lambda_max(L) near N)"
        )
    return out


# --- loading
# ------------------------------------------------------------------------------------------


def _coerce(key: str, f: dataclasses.Field, value: Any):
    """Check a raw YAML/CLI value against the declared type; no silent conversions except int ->
    float and the field's special words (``none`` for a cap that is off, ``auto``)."""
    typ = f.type if isinstance(f.type, str) else f.type.__name__
    special = f.metadata.get("special", {})
    if special and (value is None or isinstance(value, str)):
        word = "none" if value is None else value.strip().lower()
        if word in special:
            return special[word]
        raise ConfigError(f"{key} = {quote(value)}: must be a number or {next(iter(special))}")
    if typ == "bool":
        if not isinstance(value, bool):
            raise ConfigError(f"{key} = {quote(value)}: must be true or false")
        return value
    if typ == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and math.isfinite(value) and value.is_integer():
                return int(value)
            raise ConfigError(f"{key} = {quote(value)}: must be an integer")
        return value
    if typ == "float":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{key} = {quote(value)}: must be a number")
        value = float(value)
        if not math.isfinite(value) and _special_word(f.metadata, value) is None:
            raise ConfigError(f"{key} = {value}: must be a finite number")
        return value
    if typ == "str":
        if not isinstance(value, str):
            raise ConfigError(f"{key} = {quote(value)}: must be a string")
        return value
    raise AssertionError(f"unhandled field type {typ} for {key}")  # pragma: no cover


def _build(cls, data: Mapping[str, Any], prefix: str):
    if not isinstance(data, Mapping):
        where = prefix.rstrip(".") or "scenario"
        raise ConfigError(f"{where}: must be a mapping, got {quote(data)}")
    known = {f.name: f for f in fields(cls)}
    for k in data:
        if k not in known:
            raise ConfigError(_unknown(f"{prefix}{quote(k)[1:-1]}", str(k), known))
    kwargs = {}
    for name, value in data.items():
        f = known[name]
        key = prefix + name
        sub = f.default_factory() if f.default_factory is not dataclasses.MISSING else None
        if dataclasses.is_dataclass(sub):
            kwargs[name] = _build(type(sub), value, key + ".")
        else:
            kwargs[name] = _coerce(key, f, value)
    return cls(**kwargs)


def from_dict(data: Mapping[str, Any]) -> Config:
    """Build a Config from nested mappings (not yet validated for ranges)."""
    return _build(Config, data or {}, "")


def _unknown(dotted: str, name: str, known) -> str:
    """The message for an unknown key: the closest known one if it looks like a typo, and the
    keys allowed there."""
    close = difflib.get_close_matches(name, sorted(known), n=1, cutoff=0.6)
    hint = f"; did you mean {dotted[: len(dotted) - len(name)]}{close[0]}?" if close else ""
    return f"{dotted}: unknown key{hint} (allowed: {', '.join(sorted(known))})"


def _set_dotted(data: dict, changes: Mapping[str, Any]) -> dict:
    data = json.loads(json.dumps(data))  # deep copy of plain data
    for dotted, value in changes.items():
        parts = dotted.split(".")
        node = data
        for i, part in enumerate(parts[:-1]):
            child = node.get(part) if isinstance(node, dict) else None
            if not isinstance(child, dict):
                group = ".".join(parts[: i + 1])
                if isinstance(node, dict) and part not in node:
                    raise ConfigError(_unknown(group, part, node) + f" (in {dotted})")
                raise ConfigError(f"{dotted}: unknown key ({group} is not a group)")
            node = child
        if parts[-1] not in node:
            raise ConfigError(_unknown(dotted, parts[-1], node))
        if isinstance(node[parts[-1]], dict):
            raise ConfigError(f"{dotted}: is a group, set one of its keys")
        node[parts[-1]] = value
    return data


class _Loader(yaml.SafeLoader):
    """YAML as PyYAML's safe loader reads it, plus exponents without a dot (1e12, 5E-4), which YAML
    1.1 leaves as strings but YAML 1.2 and every user read as numbers, and minus duplicate keys,
    which it would silently resolve to the last one, and minus aliases (``*name``): a scenario is
    a few keys, and a few aliases of aliases are a document of gigabytes once anything walks it
    (a 700-byte one grew past 2 GB while an error message was being made of it)."""

    def compose_node(self, parent, index):
        if self.check_event(yaml.events.AliasEvent):
            mark = self.peek_event().start_mark
            raise yaml.composer.ComposerError(
                None, None, "an alias (*name): not allowed in a scenario", mark
            )
        return super().compose_node(parent, index)


def _mapping_without_duplicates(loader, node, deep=False):
    loader.flatten_mapping(node)
    seen = set()
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        if key in seen:
            line = key_node.start_mark.line + 1
            raise yaml.constructor.ConstructorError(
                None, None, f"duplicate key {quote(key)} (line {line})", key_node.start_mark
            )
        seen.add(key)
    return loader.construct_mapping(node, deep=deep)


_Loader.add_constructor(
    yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _mapping_without_duplicates
)
_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."),
)


def _yaml(text: str):
    try:
        return yaml.load(text, Loader=_Loader)
    except RecursionError:
        raise yaml.YAMLError("nested too deeply for a scenario") from None


def parse_set(item: str) -> tuple[str, Any]:
    """Parse ``key=value`` from the command line; the value is read as YAML (so 0.3, true, link
    work)."""
    if "=" not in item:
        raise ConfigError(f"--set {item!r}: expected key=value")
    key, raw = item.split("=", 1)
    key = key.strip()
    if not key:
        raise ConfigError(f"--set {item!r}: empty key")
    try:
        value = _yaml(raw) if raw.strip() else raw
    except yaml.YAMLError as exc:
        raise ConfigError(f"--set {item!r}: value is not valid YAML ({exc.problem})") from None
    if isinstance(value, str) and value.strip().lower() in ("nan", "inf", "-inf", "+inf", ".nan"):
        value = float(value)
    return key, value


SCENARIO_MAX_BYTES = 1 << 20  # a scenario is a few kB; anything this large is not one


def read_scenario_text(path: str | Path) -> str:
    """The text of a scenario file: a regular file of at most SCENARIO_MAX_BYTES, in UTF-8. It is
    opened without blocking (a FIFO with no writer would hold a plain open forever) and refused
    unless it is a regular file before a byte is read."""
    where = f"scenario file {quote(str(path))}"
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
        with open(fd, "rb") as fh:
            if not stat.S_ISREG(os.fstat(fh.fileno()).st_mode):
                raise ConfigError(f"{where}: not a regular file (a FIFO, device or directory)")
            data = fh.read(SCENARIO_MAX_BYTES + 1)
    except IsADirectoryError:
        raise ConfigError(f"{where}: not a regular file (a directory)") from None
    except OSError as exc:
        raise ConfigError(f"{where}: cannot be read ({exc.strerror or exc})") from None
    if len(data) > SCENARIO_MAX_BYTES:
        raise ConfigError(f"{where}: larger than {SCENARIO_MAX_BYTES >> 10} KiB, not a scenario")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{where}: not UTF-8 text (byte {exc.start})") from None


def parse_scenario_text(text: str, origin: str = "scenario") -> dict:
    try:
        data = _yaml(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        problem = str(getattr(exc, "problem", None) or exc)[:120]
        raise ConfigError(f"{quote(origin)[1:-1]}: not valid YAML{where} ({problem})") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"{origin}: must be a YAML mapping of keys, got {type(data).__name__}")
    return data


def load(path: str | Path | None = None, overrides: Mapping[str, Any] | None = None) -> Config:
    """Load a scenario file (or the built-in defaults), apply dotted overrides, validate."""
    data = {} if path is None else parse_scenario_text(read_scenario_text(path), str(path))
    data = _set_dotted(from_dict(data).to_dict(), overrides or {})
    return from_dict(data).validate()


def constraints() -> dict[str, str]:
    """Dotted key -> its allowed values in words ("(0, 1)", ">= 2", "one of ..."), for keys that
    have any."""
    out = {}

    def walk(cls, prefix):
        for f in fields(cls):
            if dataclasses.is_dataclass(
                f.default_factory if f.default_factory is not dataclasses.MISSING else None
            ):
                walk(f.default_factory, prefix + f.name + ".")
                continue
            meta = f.metadata
            if meta.get("choices"):
                out[prefix + f.name] = "one of " + ", ".join(map(str, meta["choices"]))
            elif meta.get("lo") is not None or meta.get("hi") is not None:
                out[prefix + f.name] = _describe_range(meta)

    walk(Config, "")
    return out


def describe() -> list[tuple[str, Any, str, str]]:
    """(dotted key, default, unit, help) for every field: used for docs and ROS parameter
    declarations."""
    out = []

    def walk(obj, prefix):
        for f in fields(obj):
            value = getattr(obj, f.name)
            if dataclasses.is_dataclass(value):
                walk(value, prefix + f.name + ".")
            else:
                out.append(
                    (
                        prefix + f.name,
                        value,
                        f.metadata.get("unit", ""),
                        f.metadata.get("help", ""),
                    )
                )

    walk(Config(), "")
    return out


def flatten(cfg: Config) -> dict[str, Any]:
    """{dotted key: value} of every field (e.g. ROS parameters, sweep tables)."""
    out = {}

    def walk(d, prefix):
        for k, v in d.items():
            if isinstance(v, dict):
                walk(v, prefix + k + ".")
            else:
                out[prefix + k] = v

    walk(cfg.to_dict(), "")
    return out


def from_flat(values: Mapping[str, Any]) -> Config:
    """Inverse of ``flatten`` (validated); unknown keys are rejected as everywhere."""
    return from_dict(_set_dotted(Config().to_dict(), values)).validate()
