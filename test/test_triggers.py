"""The pieces the node triggers are built from, without processes: the radio tick schedule, the
realtime pacer, the bench's CPU sampler and the async comparison's statistics."""

import numpy as np
import pytest

from conn_maint.cli import bench_async, bench_ros
from conn_maint.ros import params
from conn_maint.ros.node_base import Ticks
from conn_maint.ros.world_node import Pacer


@pytest.mark.parametrize("period", [1, 2, 7, 10, 25])
def test_something_every_n_steps_happens_at_the_tick_that_reaches_it(period):
    steps = 70 * period
    ticks = Ticks(period, steps)
    assert ticks.count() == steps // period + 1
    for every in (1, 5, 50, 1000):
        due = [k for k in range(0, steps + 1, period) if ticks.due(k, every)]
        # one tick per multiple of `every` (the first tick at or after it), plus the first and
        # the last step
        want = {0, steps} | {-(-m // period) * period for m in range(every, steps + 1, every)}
        assert set(due) == want
    assert ticks.substeps(0) == period and ticks.substeps(steps) == 0


def test_a_mission_must_end_on_a_tick():
    with pytest.raises(params.ParameterError, match="whole number of radio ticks"):
        Ticks(30, 1000)


def test_the_pacer_counts_late_ticks_against_their_wall_deadlines():
    pacer = Pacer(start_ns=1_000_000_000, dt_ns=1_000_000, tolerance_s=0.001)
    assert not pacer.ready(10, 1_009_999_999) and pacer.ready(10, 1_010_000_000)
    pacer.record(10, 1_010_500_000)  # 0.5 ms late: within the tolerance
    pacer.record(20, 1_022_000_000)  # 2 ms late
    assert pacer.counters() == dict(ticks_released=2, late_ticks=1, worst_lateness_us=2000)


def test_cpu_per_tick_from_the_first_and_last_samples(monkeypatch):
    class Child:
        def __init__(self, pid, name):
            self.pid, self.name = pid, name

        def alive(self):
            return True

    s = bench_ros.CpuSampler()
    cpu = iter([1.0, 2.0, 4.0, 8.0])
    monkeypatch.setattr(bench_ros, "cpu_seconds", lambda pid: next(cpu))
    team = [Child(1, "world"), Child(2, "robot_0")]
    s(team, 0)  # not started: ignored
    s(team, 100)  # world 1 s, robots 2 s
    s(team, 300)  # world 4 s, robots 8 s
    assert s.per_tick_ms(radio_steps=10) == pytest.approx(1e3 * 9.0 / 20)
    by_role = s.per_tick_ms_by_role(radio_steps=10)
    assert by_role == pytest.approx({"world": 1e3 * 3.0 / 20, "robots": 1e3 * 6.0 / 20})


def test_the_async_comparison_on_runs_whose_answer_is_known():
    rng = np.random.default_rng(0)

    def runs(n, p, shift=0.0):
        return [
            dict(
                connected=bool(rng.random() > p),
                min_lambda2=1.0 + shift + 0.1 * rng.normal(),
                estimate_final=2.0 + 0.1 * rng.normal(),
                ages=dict(
                    pose_age_mean_s=0.005,
                    pose_age_max_s=0.01,
                    inbox_age_mean_s=0.007,
                    inbox_age_max_s=0.02,
                ),
                realtime=dict(late_ticks=1, ticks=100),
            )
            for _ in range(n)
        ]

    same = runs(40, 0.1)
    result = bench_async.compare(runs(40, 0.1, shift=0.5), same, runs(1000, 0.1))
    assert result["min_lambda2"]["paired_difference"][1] > 0.3  # the shift is found
    assert result["min_lambda2"]["paired_t_p"] < 1e-6
    assert result["message_ages"]["inbox_age_max_s"] == 0.02 and result["ticks"] == 4000
    assert 0 <= result["p_disconnect"]["fisher_p"] <= 1
    from conn_maint.core import presets

    text = bench_async.report(presets.load("stress", **bench_async.SETTING), 40, result)
    assert "P(disconnect)" in text and "Fisher" in text


def test_mission_parts_parse_and_bad_ones_are_refused_before_anything_starts():
    import subprocess
    import sys

    from conn_maint.core import config
    from conn_maint.ros.supervisor import Part, SupervisorError, expected_ready

    assert Part.parse("all", 5).whole and not Part.parse("core", 5).robot_ids(5)
    robots = Part.parse("robots:1-3", 5)
    assert not robots.core and list(robots.robot_ids(5)) == [1, 2, 3]
    assert expected_ready(config.load(None, {"robots": 5}), robots) == {
        "/robot_1",
        "/robot_2",
        "/robot_3",
    }
    team = expected_ready(config.load(None, {"robots": 2}), Part(), "/team1")
    assert team == {
        "/team1/world",
        "/team1/relay",
        "/team1/monitor",
        "/team1/robot_0",
        "/team1/robot_1",
    }
    for bad in ("robots:3-1", "robots:0-5", "robot:1", "world"):
        with pytest.raises(SupervisorError):
            Part.parse(bad, 5)
    for args, fragment in (
        (["--part", "core"], "same --run-id and --domain-id"),
        (["--part", "robots:0-9", "--run-id", "x", "--domain-id", "9"], "not in the team"),
        (["--run-id", "a b"], "--run-id"),
    ):
        r = subprocess.run(
            [sys.executable, "-m", "conn_maint.cli.main", "run", *args],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert r.returncode == 2 and fragment in r.stderr, r.stderr
