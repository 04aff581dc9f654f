"""Configuration: defaults, the YAML file, overrides, and every kind of bad input named precisely."""

import math

import pytest

from conn_maint.core import config
from conn_maint.core.config import ConfigError


def test_default_yaml_is_the_dataclass_defaults():
    assert config.load("config/default.yaml") == config.Config()


def test_overrides_and_dotted_replace():
    cfg = config.load(None, {"channel.p_fail": 0.3, "robots": 6, "control.lowpass": False})
    assert cfg.channel.p_fail == 0.3 and cfg.robots == 6 and cfg.control.lowpass is False
    assert cfg.replace(**{"channel.noise_var": 0.5}).channel.noise_var == 0.5
    assert cfg.sigma2 == pytest.approx(16.0**2 / (2 * math.log(5)))


@pytest.mark.parametrize(
    "overrides,fragment",
    [
        ({"radio.range": -1.0}, "radio.range = -1.0: must be > 0.0"),
        ({"radio.range": 0.0}, "radio.range = 0.0: must be > 0.0"),
        ({"radio.delta": 1.0}, "radio.delta = 1.0: must be (0.0, 1.0)"),
        ({"radio.delta": 0.0}, "radio.delta = 0.0: must be (0.0, 1.0)"),
        ({"channel.p_fail": 1.5}, "channel.p_fail = 1.5: must be [0.0, 1.0]"),
        ({"channel.p_fail": -0.1}, "channel.p_fail = -0.1"),
        ({"channel.noise_var": -0.5}, "channel.noise_var = -0.5: must be >= 0.0"),
        (
            {"channel.scope": "broadcast"},
            "channel.scope = 'broadcast': must be one of sender, link",
        ),
        (
            {"channel.policy": "retry"},
            "channel.policy = 'retry': must be one of default, hold, drop",
        ),
        ({"robots": 1}, "robots = 1: must be [2, 1000]"),
        ({"robots": 2.5}, "robots = 2.5: must be an integer"),
        ({"robots": True}, "robots = True: must be an integer"),
        ({"dt": 0.0}, "dt = 0.0: must be (0.0, 1.0]"),
        ({"dt": 0.01}, "dt = 0.01: too large for the estimator gains"),
        ({"duration": -5.0}, "duration = -5.0: must be > 0.0"),
        ({"obstacles.count": -3}, "obstacles.count = -3: must be >= 0"),
        ({"channel.p_fail": float("nan")}, "channel.p_fail = nan: must be a finite number"),
        ({"duration": float("inf")}, "duration = inf: must be a finite number"),
        ({"channel.p_fail": "high"}, "channel.p_fail = 'high': must be a number"),
        ({"control.lowpass": "yes"}, "control.lowpass = 'yes': must be true or false"),
        ({"radio.power": 3}, "radio.power: unknown key"),
        ({"nonsense": 3}, "nonsense: unknown key"),
        ({"radio": 3}, "radio: is a group"),
        ({"robots.x": 3}, "robots.x: unknown key"),
        ({"robots": 30}, "estimator.k3 = 60.0: must exceed estimator.k2 * robots = 120.0"),
        ({"obstacles.x_max": 0.0}, "x_max must exceed x_min"),
    ],
)
def test_bad_values_are_named(overrides, fragment):
    with pytest.raises(ConfigError) as exc:
        config.load(None, overrides)
    assert fragment in str(exc.value)


def test_unknown_key_in_file(tmp_path):
    f = tmp_path / "s.yaml"
    f.write_text("radio:\n  range: 16\n  rnage: 3\n")
    with pytest.raises(ConfigError, match=r"radio.rnage: unknown key \(allowed: delta, range\)"):
        config.load(f)


def test_broken_yaml_and_unreadable_file(tmp_path):
    f = tmp_path / "bad.yaml"
    f.write_text("radio: [1, 2\n")
    with pytest.raises(ConfigError, match="not valid YAML at line"):
        config.load(f)
    with pytest.raises(ConfigError, match="cannot be read"):
        config.load(tmp_path / "missing.yaml")
    f.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="must be a YAML mapping"):
        config.load(f)


def test_parse_set():
    assert config.parse_set("channel.p_fail=0.3") == ("channel.p_fail", 0.3)
    assert config.parse_set("channel.scope=link") == ("channel.scope", "link")
    assert config.parse_set("control.lowpass=false") == ("control.lowpass", False)
    k, v = config.parse_set("dt=nan")
    assert k == "dt" and math.isnan(v)
    with pytest.raises(ConfigError, match="expected key=value"):
        config.parse_set("channel.p_fail")


@pytest.mark.parametrize(
    "text, value", [("1e12", 1e12), ("5E-4", 5e-4), ("-2.5e+3", -2500.0), (".5e1", 5.0)]
)
def test_exponents_without_a_dot_are_numbers(tmp_path, text, value):
    """YAML 1.1 (PyYAML) reads 1e12 as a string; on the command line and in scenario files it is a number."""
    assert config.parse_set(f"control.gain_cap={text}") == ("control.gain_cap", value)
    f = tmp_path / "s.yaml"
    f.write_text(f"control:\n  uc_max: {text}\n")
    assert config.parse_scenario_text(f.read_text()) == {"control": {"uc_max": value}}
    for almost in ("1e", "e5", "1e5x"):
        assert config.parse_set(f"channel.scope={almost}")[1] == almost
