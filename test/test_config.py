"""Configuration: defaults, the YAML file, overrides, and every kind of bad input named
precisely."""

import math
import os
import subprocess
import sys
import time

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
        ConfigError,
        match=r"radio.rnage: unknown key; did you mean radio.range\? "
        r"\(allowed: delta, period, range\)",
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


BOMB = (
    "robots: [&a [1, 1, 1, 1, 1, 1, 1, 1, 1], "
    + ", ".join(f"&{chr(98 + i)} [" + ", ".join([f"*{chr(97 + i)}"] * 9) + "]" for i in range(8))
    + "]\n"
)


@pytest.mark.timeout(60)
def test_an_alias_bomb_under_a_real_key_is_refused_before_anything_walks_it(tmp_path, reliability):
    """700 bytes that grow past 2 GB once expanded: refused as it is read, in one line."""
    f = tmp_path / "bomb.yaml"
    f.write_text(BOMB)
    assert len(BOMB) < 1000
    t0 = time.monotonic()
    r = subprocess.run(
        [sys.executable, "-m", "conn_maint.cli.main", "sim", "--scenario", str(f)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    took = time.monotonic() - t0
    assert r.returncode == 2 and "an alias (*name): not allowed" in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and took < 30
    reliability(
        f"a {len(BOMB)}-byte scenario with aliases of aliases under `robots:` (a YAML bomb)",
        "refused as it is read, before anything expands it: exit 2, one line",
        f"exit 2 after {took:.1f} s: `{r.stderr.strip()[:110]}`",
    )


@pytest.mark.timeout(60)
@pytest.mark.parametrize("verb", ["sim", "run"])
def test_a_fifo_as_scenario_is_refused_at_once(tmp_path, verb, reliability):
    fifo = tmp_path / "scenario.fifo"
    os.mkfifo(fifo)  # nobody will ever write to it
    r = subprocess.run(
        [sys.executable, "-m", "conn_maint.cli.main", verb, "--scenario", str(fifo)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2 and "not a regular file" in r.stderr, r.stderr
    reliability(
        f"conn-maint {verb} --scenario naming a FIFO with no writer",
        "refused at once (it is opened without blocking and checked before it is read)",
        f"exit 2: `{r.stderr.strip()[:100]}`",
    )


@pytest.mark.parametrize(
    "sets, fragment",
    [
        (["dt=1e-20"], "5e+20 steps"),
        (["dt=1e-20", "duration=0.01"], "1e+18 steps"),
    ],
)
def test_a_step_count_past_its_bound_is_refused_in_one_line(sets, fragment, reliability):
    args = [x for s in sets for x in ("--set", s)]
    r = subprocess.run(
        [sys.executable, "-m", "conn_maint.cli.main", "sim", *args],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2 and fragment in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert "more than 1e+09" in r.stderr
    reliability(
        f"sim --set {' --set '.join(sets)}",
        "exit 2 with one line: the step count and its bound (10^9)",
        f"exit 2: `{r.stderr.strip()[:110]}`",
    )


def test_a_typo_in_a_key_gets_a_suggestion():
    with pytest.raises(
        ConfigError, match=r"channel.p_fial: unknown key; did you mean channel.p_fail"
    ):
        config.load(None, {"channel.p_fial": 0.3})
    with pytest.raises(ConfigError, match=r"chanel: unknown key; did you mean channel\?"):
        config.load(None, {"chanel.p_fail": 0.3})


def test_a_dimensionless_bound_has_no_stray_unit():
    with pytest.raises(ConfigError) as exc:
        config.load(None, {"channel.noise_var": -1.0})
    assert str(exc.value) == "channel.noise_var = -1.0: must be >= 0.0"
    with pytest.raises(ConfigError, match=r"must be >= 0.0 \[1/s\]$"):
        config.load(None, {"estimator.kp": -1.0})


def test_the_duration_of_a_batch_is_in_its_work_estimate(reliability):
    """The spectrum's flushes per step grow with the mission's low bins: a 5000 s batch is hours,
    and says so. A larger team costs more per robot-step; more cores divide the time."""
    from conn_maint.cli import common

    long = config.load(None, {"duration": 5000.0})
    short = config.load(None, {"duration": 500.0})
    robot_steps, hours = common.work_seconds([(8, long)], cores=2)
    _, tenth = common.work_seconds([(8, short)], cores=2)
    assert robot_steps == 8 * 5 * long.steps
    assert hours > 3600 and hours / tenth > 10 * 9  # about quadratic in the duration
    assert common.work_seconds([(8, long)], cores=4)[1] == pytest.approx(hours / 2)
    paper = config.load(None, {"dt": 1e-4})  # 5 s: the spectrum a small share
    ten = config.load(None, {"dt": 1e-4, "robots": 10})
    per_robot_step = [
        common.work_seconds([(1, c)], cores=1)[1] / (c.robots * c.steps) for c in (paper, ten)
    ]
    assert per_robot_step[1] > 1.5 * per_robot_step[0]
    # on one core, so that the estimate is over the announcement's 10 minutes on any machine
    one_core = {min(os.sched_getaffinity(0))}
    proc = subprocess.Popen(
        [sys.executable, "-m", "conn_maint.cli.main", "sim", "--seeds", "8"]
        + ["--duration", "5000"],
        preexec_fn=lambda: os.sched_setaffinity(0, one_core),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        first = proc.stderr.readline()
    finally:
        proc.kill()
        proc.communicate(timeout=60)
    assert "2e+08 robot-steps, about" in first and " h at ~" in first, first
    assert " M robot-steps/s on 1 core;" in first, first
    reliability(
        "sim --seeds 8 --duration 5000 on one core (its cost per step grows with the duration)",
        "announced with an estimate that counts the spectrum's flushes and the cores",
        f"first line: `{first.strip()[:120]}`",
    )
