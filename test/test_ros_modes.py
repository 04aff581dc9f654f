"""The distributed system's triggers beyond lockstep: a radio ticking slower than dt, ticks paced
by the wall clock (--realtime), every node on its own timer (--async), and several robots in one
process (--robots-per-process). Real processes, each run on its own free ROS_DOMAIN_ID with
localhost-only discovery."""

import json
import os
import signal
import subprocess
import sys
import time

import pytest
from missions import alive, assert_equals_batch, child_pids, read_until, start_mission

from conn_maint.core import config, graph
from conn_maint.recording import summary

pytestmark = pytest.mark.timeout(600)


def run(tmp_path, sets: dict, *flags):
    out = tmp_path / "run.mcap"
    args = [x for k, v in sets.items() for x in ("--set", f"{k}={v}")]
    proc = subprocess.run(
        [sys.executable, "-m", "conn_maint.cli.main", "run", "--out", str(out), "--json"]
        + args
        + list(flags),
        capture_output=True,
        text=True,
        timeout=500,
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert not any(alive(p) for p in child_pids(proc.stderr))
    return json.loads(proc.stdout), out, proc.stderr


def test_realtime_releases_ticks_on_the_wall_clock_and_still_equals_sim(tmp_path):
    sets = {"robots": 4, "duration": 1.0, "radio.period": 0.02}
    s, out, err = run(tmp_path, sets, "--realtime")
    rt = s["realtime"]
    assert rt["ticks"] == 51 and rt["radio_period_s"] == pytest.approx(0.02)
    assert 0 <= rt["late_ticks"] <= rt["ticks"] and rt["worst_lateness_s"] >= 0
    # sim time = wall time: the world cannot step faster than the wall clock (dt = 1 ms)
    world = [ln for ln in err.splitlines() if ln.startswith("[core] world")][-1]
    steps_per_s = float(world.rsplit(" steps/s", 1)[0].rsplit(" ", 1)[-1])
    assert "ticks late" in world and steps_per_s <= 1000 * 1.02
    assert_equals_batch(out, sets)


def test_async_nodes_on_their_own_timers_complete_and_record_message_ages(tmp_path):
    sets = {"robots": 4, "duration": 1.0, "radio.period": 0.01}
    s, out, err = run(tmp_path, sets, "--async")
    assert s["complete"] and s["steps_recorded"] == s["steps_expected"] == 1001
    ages = s["message_ages"]
    assert ages["robot_ticks"] == 4 * 101
    for kind in ("pose", "inbox"):
        assert 0 <= ages[f"{kind}_age_mean_s"] <= ages[f"{kind}_age_max_s"] < 1.0
    # the record's lambda2 is that of the positions the world moved the robots through
    cfg = config.load(None, sets)
    ser = summary.series(out, 4, linear=True)
    for k in (0, 5, 10, 555, 1000):
        p = ser["positions"][k]
        want = graph.lambda2(graph.weights(p, cfg.radio.range, cfg.sigma2))
        assert ser["lambda2"][k] == pytest.approx(want, abs=1e-9)
    # and not a lockstep run in disguise: the world says it ran on its own clock
    assert "world (async)" in err


def test_several_robots_per_process_equal_sim(tmp_path):
    sets = {"robots": 5, "duration": 0.5, "radio.period": 0.005}
    s, out, err = run(tmp_path, sets, "--robots-per-process", "2")
    assert "started robots_0-1" in err and "started robots_2-3" in err and "started robot_4" in err
    assert len(child_pids(err)) == 1 + 3  # the core, and three robot processes
    assert_equals_batch(out, sets)
    # a record with telemetry once per tick of 5 steps: the report plots it on its own times
    rep = subprocess.run(
        [sys.executable, "-m", "conn_maint.cli.main", "report", str(out)]
        + ["--out", str(tmp_path / "rep")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert rep.returncode == 0, rep.stderr


def test_a_killed_process_of_several_robots_fails_them_all_and_the_others_go_on(tmp_path):
    proc, out = start_mission(
        tmp_path,
        "--robots-per-process",
        "2",
        "--allow-robot-failures",
        "--json",
        "--set",
        "radio.period=0.01",
        robots="5",
        duration="40",  # ~2000 steps/s: the kill lands well before the end on any machine
    )
    lines, pids = read_until(proc, "starting")
    assert "robots_2-3" in pids, "".join(lines)
    time.sleep(1.0)
    os.kill(pids["robots_2-3"], signal.SIGKILL)
    stdout, rest = proc.communicate(timeout=300)
    err = "".join(lines) + rest
    assert proc.returncode == 0, err[-3000:]
    assert not any(alive(p) for p in pids.values())
    s = json.loads(stdout)
    assert sorted(f["robot"] for f in s["robot_failures"]) == [2, 3]
    assert all("SIGKILL" in f["reason"] for f in s["robot_failures"])
    assert s["record_complete"] and s["steps_recorded"] == s["steps_expected"]
    assert s["equal_to_batch"] is False and not s["complete"]
