"""Lockstep is exact whatever the machine does: a node stopped for seconds (SIGSTOP, then SIGCONT;
the monitor for 5 s, after which it has a backlog to catch up) is waited for and the result still
equals the batch simulator; a robot process that dies is declared failed at once, by process
supervision, not after a timeout (test_faults); a mission starved of CPU by competing processes
declares no live robot failed."""

import json
import os
import re
import signal
import subprocess
import sys
import time

import pytest
from missions import alive, assert_equals_batch, read_until, start_mission

pytestmark = pytest.mark.timeout(600)

SETS = {"robots": 4, "duration": 1.5}


SEPARATE = ("--set", "ros.compose_core=false")  # world, relay and monitor a process each


@pytest.mark.parametrize(
    "victim, seconds, flags",
    [
        ("robot_1", 2.0, ()),
        ("core", 2.0, ()),
        ("relay", 2.0, SEPARATE),
        ("world", 2.0, SEPARATE),
        ("monitor", 5.0, SEPARATE),
    ],
)
def test_a_node_stopped_for_seconds_is_waited_for_and_changes_nothing(
    tmp_path, victim, seconds, flags, reliability
):
    proc, out = start_mission(tmp_path, "--json", *flags, robots="4", duration="1.5")
    lines, pids = read_until(proc, "starting")
    time.sleep(1.0)
    os.kill(pids[victim], signal.SIGSTOP)
    time.sleep(seconds)
    os.kill(pids[victim], signal.SIGCONT)
    stdout, rest = proc.communicate(timeout=300)
    err = "".join(lines) + rest
    assert proc.returncode == 0, err[-3000:]
    assert not any(alive(p) for p in pids.values())
    s = json.loads(stdout)
    assert s["robot_failures"] == [] and s["equal_to_batch"] is True and s["complete"], s
    assert_equals_batch(out, SETS)
    wall = float(re.search(r"complete: \d+ steps in ([\d.]+) s", err).group(1))
    reliability(
        f"{victim} process stopped (SIGSTOP) for {seconds:g} s mid-mission, then continued",
        "the lockstep waits for it; nothing stands in for its data; the result equals sim",
        "exit 0, equal_to_batch true, no robot declared failed, record = batch (1e-9); "
        f"the mission took {wall:.1f} s",
    )


def test_a_mission_starved_of_cpu_declares_no_live_robot_failed(tmp_path, reliability):
    """Two busy loops at normal priority and the mission at nice 10 on a two-core machine: every
    node runs a fraction of the time it wants, for the whole mission."""
    hogs = [
        subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(os.cpu_count())
    ]
    try:
        out = tmp_path / "run.mcap"
        t0 = time.monotonic()
        proc = subprocess.run(
            ["nice", "-n", "10", sys.executable, "-m", "conn_maint.cli.main", "run"]
            + ["--robots", "4", "--duration", "0.5", "--json", "--out", str(out)],
            capture_output=True,
            text=True,
            timeout=580,
            cwd=tmp_path,
        )
        took = time.monotonic() - t0
    finally:
        for h in hogs:
            h.kill()
            h.wait()
    assert proc.returncode == 0, proc.stderr[-3000:]
    s = json.loads(proc.stdout)
    assert s["robot_failures"] == [] and s["equal_to_batch"] is True
    assert_equals_batch(out, {"robots": 4, "duration": 0.5})
    reliability(
        f"the mission at nice 10 beside {len(hogs)} busy loops (all cores taken)",
        "no live robot is declared failed; the result equals sim",
        f"exit 0 after {took:.0f} s; no failure; record = batch (1e-9)",
    )


class _Writer:
    def __init__(self, counts: dict):
        self.counts = counts

    def write_raw(self, name: str, data: bytes, t_ns: int) -> None:
        self.counts[name] += 1


def _monitor_progress_stub(counts: dict, sent: list):
    """The monitor's progress bookkeeping alone: its methods on a stand-in with a writer that
    counts and a progress publisher that keeps what it sent (no ROS)."""
    from types import MethodType, SimpleNamespace

    from conn_maint.ros import graph_topics as gt
    from conn_maint.ros import messages
    from conn_maint.ros.monitor_node import MonitorNode

    stub = SimpleNamespace(
        ticks=SimpleNamespace(period=1),
        expected=dict.fromkeys(counts, 1501),
        names={name: name for name in counts} | {gt.LAMBDA2: "lambda2"},
        writer=_Writer(counts),
        live=None,
        recorded_at=None,
        progress_k=0,
        progress_step=0,
        dt_ns=1_000_000,
        run_id="run-test",
        steps=1500,
        last_lambda2=1.0,
        failures={},
        progress_pub=SimpleNamespace(
            publish=lambda data: sent.append(messages.parse_progress(data, "run-test").step)
        ),
    )
    for name in ("_write", "_publish_progress", "_progress_step", "_progress_caught_up"):
        setattr(stub, name, MethodType(getattr(MonitorNode, name), stub))
    return stub


def test_a_progress_held_down_by_a_topic_behind_is_sent_again_as_that_topic_catches_up():
    """After a stop, DDS may resend one topic's backlog after the poses the monitor judges by: the
    progress of tick 1100 is then held at 698 by that topic, and the world, 501 steps ahead of
    698, holds, so no later tick's progress comes. The catch-up must tell it (the world aborted
    after ros.step_timeout in one CI run before this)."""
    counts = {"poses": 1101, "lambda2": 1101, "robot_0/inbox": 699}
    sent = []
    monitor = _monitor_progress_stub(counts, sent)
    monitor._publish_progress(1100)
    assert sent == [698]
    for _ in range(1101 - 699):  # the resent backlog of robot_0/inbox, one write at a time
        monitor._write("robot_0/inbox", b"", 0)
    # every PROGRESS_EVERY steps of it, while the progress is more than that below tick 1100
    assert sent == [698, 798, 898, 998, 1098]


def test_the_progress_is_not_sent_again_in_the_steady_state():
    counts = {"poses": 1101, "lambda2": 1101, "robot_0/inbox": 1100}
    sent = []
    monitor = _monitor_progress_stub(counts, sent)
    monitor._publish_progress(1100)
    monitor._write("robot_0/inbox", b"", 0)
    assert sent == [1099]
