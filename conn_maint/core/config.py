"""Scenario configuration: frozen dataclasses grouped by concern.

Every field carries its unit, its allowed range and a one-line description in its
metadata; ``validate`` checks all of them and the cross-field stability conditions.
Loading rejects unknown keys, wrong types and non-finite numbers with a message
that names the dotted key, the value and what is allowed.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import yaml


class ConfigError(ValueError):
    """A configuration value is missing, unknown, of the wrong type or out of range."""


def _f(default, help, lo=None, hi=None, unit="", lo_open=False, hi_open=False, choices=None):
    """A dataclass field with its documentation and allowed range in metadata."""
    meta = dict(
        help=help, lo=lo, hi=hi, unit=unit, lo_open=lo_open, hi_open=hi_open, choices=choices
    )
    return field(default=default, metadata=meta)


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
    policy: str = _f(
        "default",
        "receiver's substitute for a lost value: default = upsilon* (the paper), "
        "hold = last value received on that link, drop = skip the link",
        choices=("default", "hold", "drop"),
    )
    default_value: float = _f(
        1.0, "upsilon*, the value a receiver assumes for a lost nu (policy default)"
    )


@dataclass(frozen=True)
class EstimatorConfig:
    k1: float = _f(
        60.0,
        "gain on the average of nu (kills the mean mode; needs k1 > k2*lambda2)",
        lo=0.0,
        lo_open=True,
        unit="1/s",
    )
    k2: float = _f(4.0, "gain on the Laplacian term of nu", lo=0.0, lo_open=True, unit="1/s")
    k3: float = _f(
        60.0,
        "gain on the normalisation of nu (equilibrium needs k3 > k2*lambda2)",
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


@dataclass(frozen=True)
class ControlConfig:
    lowpass: bool = _f(
        True, "true: u^c passes through 10/(s+10) (the paper's 'typically-real' agents)"
    )
    lowpass_bandwidth: float = _f(
        10.0, "corner of the first-order low-pass filter", lo=0.0, lo_open=True, unit="rad/s"
    )
    kappa: float = _f(10.0, "gain of the connectivity potential coth(lambda2 - epsilon)", lo=0.0)
    epsilon: float = _f(0.2, "connectivity threshold epsilon", lo=0.0, lo_open=True)
    gain_cap: float = _f(
        100.0, "cap on csch^2(lambda2_i - epsilon), keeps u^c finite at the singularity", lo=1.0
    )
    uc_max: float = _f(50.0, "cap on the norm of u^c", lo=0.0, lo_open=True, unit="m/s")
    below_epsilon: str = _f(
        "even",
        "gain when the estimate is below epsilon: even = csch^2 as is (weakens, "
        "the paper's law); saturate = hold the capped gain",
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
    gain: float = _f(1.0, "gain on the formation consensus term", lo=0.0, unit="1/s")


@dataclass(frozen=True)
class MigrationConfig:
    vx: float = _f(8.0, "common reference velocity, x component", unit="m/s")
    vy: float = _f(0.0, "common reference velocity, y component", unit="m/s")


@dataclass(frozen=True)
class ObstaclesConfig:
    count: int = _f(150, "number of random point obstacles", lo=0)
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
    max_tries: int = _f(1000, "draws allowed to find a connected initial placement", lo=1)


@dataclass(frozen=True)
class RosConfig:
    step_timeout: float = _f(
        10.0,
        "lockstep watchdog: abort when a step waits longer than this (wall clock) with "
        "no robot answering, or the recorder not catching up",
        lo=0.0,
        lo_open=True,
        unit="s",
    )
    robot_timeout: float = _f(
        3.0,
        "a robot whose cmd_vel is this late (wall clock) while the others answered is "
        "declared failed: it stops where it is and leaves the radio graph",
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
    viz_every: int = _f(50, "publish /viz/markers every this many steps", lo=1)
    radio_timeout: float = _f(
        1.0,
        "a radio message missing this long (wall clock) is taken as lost by DDS: the "
        "relay delivers without it, a robot steps with an empty inbox (both counted)",
        lo=0.0,
        lo_open=True,
        unit="s",
    )


@dataclass(frozen=True)
class Config:
    robots: int = _f(5, "number of robots N", lo=2, hi=1000)
    seed: int = _f(0, "root random seed of the run", lo=0, hi=2**63 - 1)
    duration: float = _f(5.0, "mission length T", lo=0.0, lo_open=True, unit="s")
    dt: float = _f(
        1e-3, "integration step (forward Euler)", lo=0.0, lo_open=True, hi=1.0, unit="s"
    )
    radio: RadioConfig = field(default_factory=RadioConfig)
    channel: ChannelConfig = field(default_factory=ChannelConfig)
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
    def sigma2(self) -> float:
        """sigma^2 = R^2 / (2 ln(1/Delta)), so that a_ij(R) = Delta."""
        return self.radio.range**2 / (2.0 * math.log(1.0 / self.radio.delta))

    def validate(self) -> Config:
        _validate_fields(self, "")
        _validate_cross(self)
        return self

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)

    def replace(self, **changes: Any) -> Config:
        """A copy with dotted keys changed, validated: ``cfg.replace(**{"channel.p_fail": 0.3})``."""
        return from_dict(_set_dotted(self.to_dict(), changes)).validate()


# --- validation ---------------------------------------------------------------------------------------


def _describe_range(meta) -> str:
    lo, hi = meta["lo"], meta["hi"]
    if lo is not None and hi is not None:
        return f"{'(' if meta['lo_open'] else '['}{lo}, {hi}{')' if meta['hi_open'] else ']'}"
    if lo is not None:
        return f"{'>' if meta['lo_open'] else '>='} {lo}"
    return f"{'<' if meta['hi_open'] else '<='} {hi}"


def _validate_fields(obj, prefix: str) -> None:
    for f in fields(obj):
        key = prefix + f.name
        value = getattr(obj, f.name)
        if dataclasses.is_dataclass(value):
            _validate_fields(value, key + ".")
            continue
        meta = f.metadata
        if isinstance(value, float) and not math.isfinite(value):
            raise ConfigError(f"{key} = {value}: must be a finite number")
        if meta.get("choices") and value not in meta["choices"]:
            raise ConfigError(f"{key} = {value!r}: must be one of {', '.join(meta['choices'])}")
        lo, hi = meta.get("lo"), meta.get("hi")
        bad = (lo is not None and (value < lo or (meta["lo_open"] and value == lo))) or (
            hi is not None and (value > hi or (meta["hi_open"] and value == hi))
        )
        if bad:
            unit = f" {meta['unit']}" if meta.get("unit") else ""
            raise ConfigError(f"{key} = {value}: must be {_describe_range(meta)}{unit}")


def _validate_cross(cfg: Config) -> None:
    ros = cfg.ros
    # A robot that lost one inbox in transport waits radio_timeout before stepping: it must not be declared
    # failed for that, and failures must be found before the whole step is abandoned.
    if not ros.radio_timeout < ros.robot_timeout < ros.step_timeout:
        raise ConfigError(
            f"ros.robot_timeout = {ros.robot_timeout}: must lie between ros.radio_timeout = "
            f"{ros.radio_timeout} and ros.step_timeout = {ros.step_timeout} (exclusive)"
        )
    est = cfg.estimator
    # Weights are <= 1, so lambda2 <= N for every graph of N robots: these bounds hold whatever the motion.
    n = cfg.robots
    if est.k3 <= est.k2 * n:
        raise ConfigError(
            f"estimator.k3 = {est.k3}: must exceed estimator.k2 * robots = {est.k2 * n} "
            "(the estimator's equilibrium needs k3 > k2*lambda2, and lambda2 <= N)"
        )
    if est.k1 <= est.k2 * n:
        raise ConfigError(
            f"estimator.k1 = {est.k1}: must exceed estimator.k2 * robots = {est.k2 * n} "
            "(the mean mode of nu must decay: k1 > k2*lambda2, and lambda2 <= N)"
        )
    # Fastest estimator rates: lambda_max(L) <= N for weights in [0, 1] (L is dominated by the complete
    # graph's), so the consensus modes decay at most at gamma + K_P*N and the nu modes at k1 + k2*N + 2*k3.
    # Forward Euler is stable below dt*rate = 2; we ask for < 1 so the slower modes stay accurate.
    fastest = max(est.gamma + est.kp * n, est.k1 + est.k2 * n + 2 * est.k3)
    if cfg.dt * fastest >= 1.0:
        raise ConfigError(
            f"dt = {cfg.dt}: too large for the estimator gains, dt*max(gamma + kp*robots, "
            f"k1 + k2*robots + 2*k3) = {cfg.dt * fastest:.3g} must be < 1"
        )
    if cfg.dt >= cfg.duration:
        raise ConfigError(f"dt = {cfg.dt}: must be smaller than duration = {cfg.duration}")
    ob = cfg.obstacles
    if ob.count > 0 and (ob.x_max <= ob.x_min or ob.y_max <= ob.y_min):
        raise ConfigError(
            f"obstacles region [{ob.x_min}, {ob.x_max}] x [{ob.y_min}, {ob.y_max}]: "
            "x_max must exceed x_min and y_max exceed y_min"
        )


# --- loading ------------------------------------------------------------------------------------------


def _coerce(key: str, f: dataclasses.Field, value: Any):
    """Check a raw YAML/CLI value against the declared type; no silent conversions except int -> float."""
    typ = f.type if isinstance(f.type, str) else f.type.__name__
    if typ == "bool":
        if not isinstance(value, bool):
            raise ConfigError(f"{key} = {value!r}: must be true or false")
        return value
    if typ == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and math.isfinite(value) and value.is_integer():
                return int(value)
            raise ConfigError(f"{key} = {value!r}: must be an integer")
        return value
    if typ == "float":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{key} = {value!r}: must be a number")
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(f"{key} = {value}: must be a finite number")
        return value
    if typ == "str":
        if not isinstance(value, str):
            raise ConfigError(f"{key} = {value!r}: must be a string")
        return value
    raise AssertionError(f"unhandled field type {typ} for {key}")  # pragma: no cover


def _build(cls, data: Mapping[str, Any], prefix: str):
    if not isinstance(data, Mapping):
        raise ConfigError(f"{prefix.rstrip('.') or 'scenario'}: must be a mapping, got {data!r}")
    known = {f.name: f for f in fields(cls)}
    for k in data:
        if k not in known:
            raise ConfigError(f"{prefix}{k}: unknown key (allowed: {', '.join(sorted(known))})")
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


def _set_dotted(data: dict, changes: Mapping[str, Any]) -> dict:
    data = json.loads(json.dumps(data))  # deep copy of plain data
    for dotted, value in changes.items():
        parts = dotted.split(".")
        node = data
        for i, part in enumerate(parts[:-1]):
            child = node.get(part) if isinstance(node, dict) else None
            if not isinstance(child, dict):
                raise ConfigError(
                    f"{dotted}: unknown key ({'.'.join(parts[: i + 1])} is not a group)"
                )
            node = child
        if parts[-1] not in node:
            raise ConfigError(f"{dotted}: unknown key")
        if isinstance(node[parts[-1]], dict):
            raise ConfigError(f"{dotted}: is a group, set one of its keys")
        node[parts[-1]] = value
    return data


class _Loader(yaml.SafeLoader):
    """YAML as PyYAML reads it, plus exponents without a dot (1e12, 5E-4), which YAML 1.1 leaves as strings
    but YAML 1.2 and every user read as numbers."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."),
)


def _yaml(text: str):
    return yaml.load(text, Loader=_Loader)


def parse_set(item: str) -> tuple[str, Any]:
    """Parse ``key=value`` from the command line; the value is read as YAML (so 0.3, true, link work)."""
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


def read_scenario_text(path: str | Path) -> str:
    try:
        return Path(path).read_text()
    except OSError as exc:
        raise ConfigError(
            f"scenario file {str(path)!r}: cannot be read ({exc.strerror})"
        ) from None


def parse_scenario_text(text: str, origin: str = "scenario") -> dict:
    try:
        data = _yaml(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise ConfigError(
            f"{origin}: not valid YAML{where} ({getattr(exc, 'problem', exc)})"
        ) from None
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
    """Dotted key -> its allowed values in words ("(0, 1)", ">= 2", "one of ..."), for keys that have any."""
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
    """(dotted key, default, unit, help) for every field: used for docs and ROS parameter declarations."""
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
