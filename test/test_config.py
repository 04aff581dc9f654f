"""Configuration: defaults, the YAML file, overrides, and every kind of bad input named
precisely."""

import math
import os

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
            {"receiver.policy": "retry"},
            "receiver.policy = 'retry': must be one of paper, hold, drop, lqe",
        ),
        ({"control.gain_cap": "lots"}, "control.gain_cap = 'lots': must be a number or none"),
        ({"control.gain_cap": 0.5}, "control.gain_cap = 0.5: must be >= 1.0 or none"),
        ({"control.kappa": float("inf")}, "control.kappa = inf: must be a finite number"),
        ({"radio.period": 0.0015}, "radio.period = 0.0015: must be 0 or a whole multiple of dt"),
        ({"radio.period": 0.0005}, "radio.period = 0.0005: must be 0 or a whole multiple of dt"),
        ({"radio.period": 6.0}, "radio.period = 6.0: longer than duration"),
        (
            {"control.gain_cap": "none", "control.below_epsilon": "saturate"},
            "control.gain_cap must be finite",
        ),
        ({"estimator.gamma": 2000.0}, "dt = 0.001: too large for the estimator gains"),
        ({"robots": 1}, "robots = 1: must be [2, 1000]"),
        ({"robots": 2.5}, "robots = 2.5: must be an integer"),
        ({"robots": True}, "robots = True: must be an integer"),
        ({"dt": 0.0}, "dt = 0.0: must be (0.0, 1.0]"),
        ({"dt": 0.01}, "dt = 0.01: too large for the estimator gains"),
        ({"receiver.lqe_r": -1.0}, "receiver.lqe_r = -1.0: must be >= 0.0 or auto"),
        ({"duration": -5.0}, "duration = -5.0: must be (0.0, 1000000.0]"),
        ({"obstacles.count": -3}, "obstacles.count = -3: must be [0, 1000000]"),
        ({"channel.p_fail": float("nan")}, "channel.p_fail = nan: must be a finite number"),
        ({"duration": float("inf")}, "duration = inf: must be a finite number"),
        ({"channel.p_fail": "high"}, "channel.p_fail = 'high': must be a number"),
        ({"control.lowpass": "yes"}, "control.lowpass = 'yes': must be true or false"),
        ({"radio.power": 3}, "radio.power: unknown key"),
        ({"nonsense": 3}, "nonsense: unknown key"),
        ({"radio": 3}, "radio: is a group"),
        ({"robots.x": 3}, "robots.x: unknown key"),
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
    with pytest.raises(
        ConfigError, match=r"radio.rnage: unknown key \(allowed: delta, period, range\)"
    ):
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
    """YAML 1.1 (PyYAML) reads 1e12 as a string; on the command line and in scenario files it is a
    number."""
    assert config.parse_set(f"control.gain_cap={text}") == ("control.gain_cap", value)
    f = tmp_path / "s.yaml"
    f.write_text(f"control:\n  uc_max: {text}\n")
    assert config.parse_scenario_text(f.read_text()) == {"control": {"uc_max": value}}
    for almost in ("1e", "e5", "1e5x"):
        assert config.parse_set(f"channel.scope={almost}")[1] == almost


def test_caps_accept_none_and_inf_and_write_none():
    for word in ("none", "inf", None, float("inf"), "None", ".inf"):
        cfg = config.load(None, {"control.gain_cap": word, "control.uc_max": word})
        assert math.isinf(cfg.control.gain_cap) and math.isinf(cfg.control.uc_max)
        assert cfg.to_dict()["control"]["gain_cap"] == "none"
        assert config.from_dict(cfg.to_dict()).validate() == cfg
    assert config.parse_set("control.gain_cap=none") == ("control.gain_cap", "none")


def test_paper_preset_loads_with_its_literal_law():
    cfg = config.load("config/paper.yaml")
    assert math.isinf(cfg.control.gain_cap) and math.isinf(cfg.control.uc_max)
    assert cfg.dt == 1e-4 and cfg.control.lowpass and cfg.estimator.init == "common"


def test_lambda2_conditions_are_warnings_with_their_numbers_not_errors():
    """k1, k3 > k2 lambda2 depend on the graph: a regime worth studying, so it loads, with a
    warning."""
    cfg = config.load(None, {"estimator.k1": 12.0})
    assert any(
        "estimator.k1 = 12.0 <= k2*robots = 20" in w and "lambda2 < k1/k2 = 3" in w
        for w in cfg.warnings()
    )
    cfg = config.load(None, {"robots": 30})
    assert any("estimator.k3 = 60.0 <= k2*robots = 120" in w for w in cfg.warnings())
    assert any("forward Euler may lose accuracy" in w for w in cfg.warnings())
    assert config.Config().warnings() == []


def test_documented_robot_range_is_what_validation_accepts_with_default_gains():
    for n in (2, 50, 1000):
        assert config.load(None, {"robots": n}).robots == n


def test_duplicate_yaml_keys_are_refused(tmp_path):
    f = tmp_path / "dup.yaml"
    f.write_text("channel:\n  p_fail: 0.1\n  p_fail: 0.4\n")
    with pytest.raises(ConfigError, match="duplicate key 'p_fail' \\(line 3\\)"):
        config.load(f)


def test_non_utf8_directories_fifos_and_huge_files_are_refused_with_one_line(tmp_path):
    bad = tmp_path / "latin1.yaml"
    bad.write_bytes("robots: 5 # d\xe9j\xe0\n".encode("latin-1"))
    with pytest.raises(ConfigError, match="not UTF-8 text"):
        config.load(bad)
    with pytest.raises(ConfigError, match="not a regular file|cannot be read"):
        config.load(tmp_path)
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    with pytest.raises(ConfigError, match="not a regular file"):
        _open_nonblocking(fifo)
    big = tmp_path / "big.yaml"
    big.write_bytes(b"#" * (config.SCENARIO_MAX_BYTES + 10))
    with pytest.raises(ConfigError, match="larger than"):
        config.load(big)


def _open_nonblocking(path):
    """A FIFO would block open() until a writer appears: a writer is opened first, then the
    reader."""
    fd = os.open(path, os.O_RDWR | os.O_NONBLOCK)
    try:
        return config.read_scenario_text(path)
    finally:
        os.close(fd)


def test_messages_quote_only_a_short_prefix_of_a_huge_value():
    with pytest.raises(ConfigError) as exc:
        config.load(None, {"channel.scope": "x" * 100_000})
    assert len(str(exc.value)) < 200
