"""Faults, round 2: nothing hangs and nothing outlives its parent (issue 17, sections 4 and 5).

- the supervisor SIGKILLed (during start-up and mid-mission): every child it started is gone
  within 10 s, and its temporary folder is cleaned up by the next supervisor;
- a sweep SIGKILLed: its worker processes are gone within 10 s;
- floods of stale messages on one topic: the mission ends by itself with its exit code and what
  it lacks, every process ends; none waits forever;
- another run's recording played into a live mission's domain: the mission's computation and its
  record are its own (equal to the batch simulator), the foreign messages counted.

Real processes, signals and files; each mission on its own free ROS_DOMAIN_ID.
"""

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from missions import alive, read_until, start_mission, start_rogue

from conn_maint.core import config
from conn_maint.recording import summary
from conn_maint.ros import supervisor
from conn_maint.sim import batch

pytestmark = pytest.mark.timeout(600)


def running(pid: int) -> bool:
    """The process exists and is not a zombie (spawned pool workers do not name conn_maint in
    their command line, so ``alive`` cannot tell them)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def gone_within(pids, seconds, check=alive) -> float | None:
    """Seconds until every pid is gone (None if one outlived ``seconds``)."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < seconds:
        if not any(check(p) for p in pids):
            return time.monotonic() - t0
        time.sleep(0.1)
    return None


def children_of(pid: int) -> list[int]:
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.append(int(stat.parent.name))
    return out


# the core's process is started first (world, relay and monitor in one, or the world alone)
@pytest.mark.parametrize(
    "when", [r"started (core|world) pid", "nodes ready"], ids=["core started", "nodes ready"]
)
def test_supervisor_killed_takes_every_child_with_it(tmp_path, when, reliability):
    proc, _ = start_mission(tmp_path, robots="3", duration="60")
    lines, pids = read_until(proc, when)
    # (a pattern never printed would wait to the mission's end, where no folder is left to see)
    assert lines and re.search(when, lines[-1]), lines
    if when == "nodes ready":
        time.sleep(2.0)  # mid-mission
    rundirs = list(supervisor.rundir_root().glob(f"{supervisor.RUNDIR_PREFIX}{proc.pid}_*"))
    os.kill(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=30)
    took = gone_within(list(pids.values()), 10.0)
    assert took is not None, [p for p in pids.values() if alive(p)]
    supervisor.remove_stale_rundirs()  # what the next supervisor does first
    assert rundirs and not any(d.exists() for d in rundirs)
    reliability(
        f"supervisor SIGKILLed ({'during start-up' if when != 'nodes ready' else 'mid-mission'})",
        "every child it started ends within 10 s (parent-death signal); the next supervisor "
        "removes its temporary folder",
        f"{len(pids)} {'child' if len(pids) == 1 else 'children'} gone after {took:.1f} s; "
        "folder removed",
    )


def test_sweep_killed_takes_its_workers_with_it(tmp_path, reliability):
    sweep = subprocess.Popen(
        [sys.executable, "-m", "conn_maint.cli.main", "sweep", "--grid"]
        + ["channel.p_fail=0,0.1,0.2,0.3", "--seeds", "50", "--duration", "60"]
        + ["--out", str(tmp_path / "s.csv"), "--workers", "2"],
        stderr=subprocess.DEVNULL,
    )
    deadline = time.monotonic() + 120
    workers = []
    while len(workers) < 2 and time.monotonic() < deadline:
        time.sleep(0.5)
        workers = [p for p in children_of(sweep.pid) if running(p)]
    assert len(workers) >= 2, "the sweep's workers did not start"
    os.kill(sweep.pid, signal.SIGKILL)
    sweep.wait(timeout=30)
    took = gone_within(workers, 10.0, running)
    assert took is not None, [p for p in workers if running(p)]
    reliability(
        "sweep SIGKILLed while its workers run",
        "every worker ends within 10 s (parent-death signal)",
        f"{len(workers)} workers gone after {took:.1f} s",
    )


@pytest.mark.parametrize("topic", ["/clock", "robot_0/telemetry"])
def test_a_flood_of_stale_messages_never_hangs_a_mission(tmp_path, topic, reliability):
    # the hang guards shorter than their defaults, so a mission the flood stalls ends sooner
    guards = ["--set", "ros.step_timeout=10", "--set", "ros.robot_timeout=5"]
    proc, out = start_mission(tmp_path, "--json", *guards, robots="3", duration="4")
    lines, pids = read_until(proc, "nodes ready")
    rogue = start_rogue(lines, "3", "0.001", "--flood", topic, "8")
    t0 = time.monotonic()
    try:
        stdout, rest = proc.communicate(timeout=300)  # a hang fails here
    finally:
        rogue_out, _ = rogue.communicate(timeout=60)
    took = time.monotonic() - t0
    err = "".join(lines) + rest
    assert not any(alive(p) for p in pids.values())
    sent = int(re.findall(r"rogue: sent (\d+)", rogue_out)[-1])
    if proc.returncode in (0, supervisor.EXIT_ROBOT_FAILED):
        s = json.loads(stdout)
        assert s["record_complete"] and s["steps_recorded"] == s["steps_expected"]
        outcome = f"exit {proc.returncode}, record complete"
        if s["robot_failures"]:  # its messages displaced from a queue: declared, not hung
            outcome += f", robot(s) {[f['robot'] for f in s['robot_failures']]} declared failed"
    else:
        # ended by a deadline, saying what was missing
        said = ("missing", "no ", "not caught up")
        assert "supervisor: error:" in err and any(w in err for w in said), err[-3000:]
        outcome = f"exit {proc.returncode}: " + err.split("supervisor: error:")[-1].strip()[:120]
    reliability(
        f"a flood of stale messages on {topic} ({sent} sent in 8 s) during a mission",
        "the mission ends by itself (every wait has a deadline), with its exit code and what it "
        "lacks; every process ends",
        f"{outcome}; ended {took:.0f} s after the flood began",
    )


def test_another_runs_recording_played_into_a_live_mission_changes_nothing(tmp_path, reliability):
    sets = {"robots": 3, "duration": 1.0}
    other = tmp_path / "other.mcap"
    made = subprocess.run(
        [sys.executable, "-m", "conn_maint.cli.main", "run", "--robots", "3", "--duration", "1"]
        + ["--seed", "7", "--out", str(other)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert made.returncode == 0, made.stderr[-2000:]
    live = tmp_path / "live"
    live.mkdir()
    proc, out = start_mission(live, "--json", robots="3", duration="1")
    lines, pids = read_until(proc, "ROS_DOMAIN_ID")  # the replay starts with the nodes
    domain = re.search(r"ROS_DOMAIN_ID=(\d+)", "".join(lines)).group(1)
    replay = subprocess.Popen(
        [sys.executable, "-m", "conn_maint.cli.main", "replay", str(other), "--loop"]
        # 1 s of the other run in 50 s (about 1200 messages/s): a second team on the air, not a
        # flood (floods, which can displace queued messages, are the test above)
        + ["--rate", "0.02", "--domain-id", domain],
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        stdout, rest = proc.communicate(timeout=400)
    finally:
        replay.send_signal(signal.SIGINT)
        replay.communicate(timeout=60)
    err = "".join(lines) + rest
    assert proc.returncode == 0, err[-3000:]
    s = json.loads(stdout)
    foreign = sum(r.get("foreign_run", 0) for r in s["rejected"].values())
    assert s["complete"] and foreign > 0, s["rejected"]
    cfg = config.load(None, sets)
    ref = batch.simulate(cfg, [cfg.seed], record_runs=[0], record_every=1).trace.arrays()
    ros = summary.series(out, 3)
    for key in ("positions", "lambda2", "estimates", "u_c", "u_c_filtered"):
        np.testing.assert_allclose(ros[key], ref[key][:, 0], rtol=0, atol=1e-9, err_msg=key)
    reliability(
        "another run's recording (seed 7) replayed in a loop into a live mission's domain",
        "no foreign message reaches a computation or the record: those with a run id are "
        "refused by it, geometry messages by their content (each robot is where its own path "
        "ended); they are counted",
        f"{foreign} messages dropped as foreign_run; the record equals the batch simulator "
        "(1e-9); exit 0",
    )
