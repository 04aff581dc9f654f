"""Faults injected for real: nodes killed, signals at any moment, bad outputs and parameters.

Each test starts its own mission (own ROS_DOMAIN_ID, localhost discovery) and checks by PID that no
process it started is left.
"""

import errno
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from missions import alive, read_until, start_mission

from conn_maint import files
from conn_maint.core import config, graph
from conn_maint.processes.domains import DomainLease
from conn_maint.recording import bag, summary

pytestmark = pytest.mark.timeout(300)


@pytest.mark.parametrize("victim", ["relay", "world"])
def test_relay_or_world_killed_stops_the_mission_cleanly(tmp_path, victim, reliability):
    """World, relay and monitor in a process each (by default they share one: a kill of that is
    the monitor's, test_ros_system)."""
    proc, out = start_mission(tmp_path, "--set", "ros.compose_core=false")
    lines, pids = read_until(proc, "starting")
    time.sleep(3.0)
    t = time.monotonic()
    os.kill(pids[victim], signal.SIGKILL)
    _, rest = proc.communicate(timeout=60)
    took = time.monotonic() - t
    err = "".join(lines) + rest
    assert proc.returncode not in (0, None) and took < 20, err[-2000:]
    assert f"{victim} (pid {pids[victim]}) exit -9" in err  # says which node and how it ended
    assert not any(alive(p) for p in pids.values())
    # the monitor finalised the file on its way out, apart from --out: the mission did not finish
    assert not out.exists()
    st = bag.read_run_info(files.partial_path(out))["status"]
    assert st.verdict() == "incomplete" and not st["truncated"] and not st["corrupt"]
    reliability(
        f"{victim} killed with SIGKILL mid-mission (ros.compose_core false: a process each)",
        "the supervisor stops the mission within seconds, "
        "says why, exits non-zero; the MCAP is finalised up to that point, under <out>.partial",
        f"exit {proc.returncode} after {took:.1f} s naming `{victim} (pid ...) exit -9`; no "
        "process left; "
        "MCAP finalised and marked incomplete, nothing at --out",
    )


@pytest.mark.parametrize("sig,code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_signal_during_startup_leaves_no_process(tmp_path, sig, code, reliability):
    proc, _ = start_mission(tmp_path)
    lines, pids = read_until(proc, r"started robot_2 pid")  # every child spawned, none ready yet
    proc.send_signal(sig)
    _, rest = proc.communicate(timeout=60)
    assert proc.returncode == code, "".join(lines) + rest
    assert set(pids) == {"core", "robot_0", "robot_1", "robot_2"}
    assert not any(alive(p) for p in pids.values())
    reliability(
        f"{signal.Signals(sig).name} to the supervisor during start-up",
        f"every child gone, exit {code}",
        f"exit {proc.returncode}; all {len(pids)} children gone (checked by PID)",
    )


@pytest.mark.parametrize("sig,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_mid_mission_stops_every_process_and_finalises_the_record(
    tmp_path, sig, code, reliability
):
    proc, out = start_mission(tmp_path)
    lines, pids = read_until(proc, "starting")
    time.sleep(3.0)
    proc.send_signal(sig)
    _, rest = proc.communicate(timeout=60)
    err = "".join(lines) + rest
    assert proc.returncode == code, err[-3000:]
    assert len(pids) == 4 and not any(alive(p) for p in pids.values())
    assert f"{signal.Signals(sig).name} received" in err
    # finalised (footer, CRCs) but the mission did not finish: it is kept apart, never at --out
    assert not out.exists()
    kept = files.partial_path(out)
    info = bag.read_run_info(kept)
    st = info["status"]
    assert st.verdict() == "incomplete" and not st["truncated"] and not st["corrupt"]
    assert info["config"]["robots"] == 3
    reliability(
        f"{signal.Signals(sig).name} to the supervisor mid-mission",
        "every child gone within 10 s, MCAP finalised under <out>.partial (never at --out), exit "
        f"{code}",
        f"exit {proc.returncode}; no process left (checked by PID); {kept.name} finalised and "
        "marked incomplete; no file at --out",
    )


def test_a_signal_inside_rclpy_is_raised_when_rclpy_returns():
    """The supervisor's handler never raises inside rclpy (where the exception would come out as
    pybind11's RuntimeError): it holds the signal and raises it after."""
    from conn_maint.ros import supervisor

    gate = supervisor._InterruptGate()
    reached = False
    with pytest.raises(supervisor._Interrupted) as raised, gate.rclpy_call():
        gate(signal.SIGTERM, None)
        gate(signal.SIGINT, None)  # a second one does not change the cause
        reached = True
    assert reached and raised.value.signum == signal.SIGTERM
    with pytest.raises(supervisor._Interrupted):  # outside rclpy: at once
        gate(signal.SIGINT, None)
    with gate.rclpy_call():  # nothing held from before
        pass
    # an error out of rclpy while a signal is held: the signal, so that nothing is left held
    with pytest.raises(supervisor._Interrupted) as raised, gate.rclpy_call():
        gate(signal.SIGINT, None)
        raise RuntimeError("Unable to convert call argument '0' to Python object")
    assert raised.value.signum == signal.SIGINT and gate.held is None


def test_signals_at_random_moments_of_a_spin_always_come_out_as_the_signal(tmp_path, reliability):
    """test/signal_probe.py: SIGTERM at random moments while a node takes nested messages, through
    the supervisor's handler. Before it, about 1 in 2000-3000 came out of rclpy as "RuntimeError:
    Unable to convert call argument '0' to Python object" (the probe's ``raise`` mode: 1 in 3000
    in each of two runs on 2026-12-24), which ended a mission's supervisor with exit 1 instead of
    143. 1000 signals take about 13 s."""
    from conn_maint.ros import dds

    trials = 1000
    with DomainLease() as lease:
        # the supervisor's transport (UDP on the loopback, no shared memory), written as it does
        env = dict(
            os.environ,
            ROS_DOMAIN_ID=str(lease.domain_id),
            **dds.write_profile(str(tmp_path), 1, 1, localhost=True),
        )
        probe = Path(__file__).with_name("signal_probe.py")
        done = subprocess.run(
            [sys.executable, str(probe), "gate", str(trials)],
            env=env,
            capture_output=True,
            text=True,
            timeout=180,
        )
    assert done.returncode == 0, done.stderr[-3000:]
    seen = json.loads(done.stdout.splitlines()[-1])
    # the fault guarded against: a signal that comes out as an error of rclpy (one the probe's
    # sender delivers late, on a machine too busy to run it, is counted apart, as not seen)
    late = sum(v for k, v in seen.items() if k.startswith("no signal within"))
    assert seen.get("interrupted", 0) + late == trials and late <= 0.1 * trials, seen
    reliability(
        "SIGTERM at random moments of the supervisor's spin, while rclpy converts messages "
        f"({trials} times)",
        "every one comes out as the signal (stop the nodes, exit 143), never as an rclpy error",
        f"{seen['interrupted']} of {trials} as the signal, none as an error"
        + (f" ({late} not within the probe's 5 s)" if late else ""),
    )


@pytest.mark.parametrize("allow", [False, True], ids=["default", "allow-robot-failures"])
def test_robot_killed_mid_mission_leaves_the_graph_and_the_others_go_on(
    tmp_path, allow, reliability
):
    flags = ["--allow-robot-failures"] if allow else []
    proc, out = start_mission(tmp_path, "--json", *flags, robots="4", duration="2")
    lines, pids = read_until(proc, "starting")
    time.sleep(2.0)
    killed = time.monotonic()
    os.kill(pids["robot_2"], signal.SIGKILL)
    seen, _ = read_until(proc, "robot_2 declared failed by the world", timeout=120)
    latency = time.monotonic() - killed
    stdout, rest = proc.communicate(timeout=240)
    err = "".join(lines + seen) + rest
    assert proc.returncode == (0 if allow else 4), err[-3000:]
    assert not any(alive(p) for p in pids.values())
    assert f"robot_2 (pid {pids['robot_2']}) exit -9 mid-mission" in err
    # process supervision, not the hang guard (ros.robot_timeout = 20 s)
    assert latency < 10.0, latency
    s = json.loads(stdout)
    assert [f["robot"] for f in s["robot_failures"]] == [2]
    assert "killed by SIGKILL" in s["robot_failures"][0]["reason"]
    # the record holds the whole mission, but it is not the batch simulator's run
    assert s["record_complete"] and not s["complete"] and s["equal_to_batch"] is False
    assert s["deviations"] == {"robots_declared_failed": 1}
    assert (
        s["steps_recorded"] == s["steps_expected"] == 2001
    )  # the others ran the mission to its end
    k = s["robot_failures"][0]["step"]  # first step robot_2 is out of the graph
    ser = summary.series(out, 4)
    p = ser["positions"]
    assert 1 < k < 2000 and np.all(
        p[k - 1 :, 2] == p[k - 1, 2]
    )  # stands still from its last missed command
    assert all(np.ptp(p[k:, i, 0]) > 0 for i in (0, 1, 3))
    assert (
        np.isnan(ser["estimates"][k:, 2]).all()
        and np.isfinite(ser["estimates"][:, [0, 1, 3]]).all()
    )
    cfg = config.from_dict(bag.read_run_info(out)["config"])
    live = [0, 1, 3]
    for step in (k - 1, k, 2000):  # the true lambda2 is the live robots' from step k on
        team = live + [2] if step < k else live
        want = graph.lambda2(graph.weights(p[step, team], cfg.radio.range, cfg.sigma2))
        assert ser["lambda2"][step] == pytest.approx(want, abs=1e-12)
    events = [m for topic, _, m in bag.read_messages(out, topics=["/world/robot_status"])]
    assert (
        events[-1].status[2].level == 2 and "SIGKILL" in events[-1].status[2].message
    )  # ERROR, recorded
    t = s["robot_failures"][0]["t"]
    reliability(
        f"robot process SIGKILLed mid-mission ({'with' if allow else 'without'} "
        "--allow-robot-failures)",
        "its supervisor reports the death at once (process supervision) and the world declares "
        "it failed with the cause: it stops, leaves the graph, the others go on; event in the "
        "MCAP and summary (equal_to_batch false); exit non-zero unless --allow-robot-failures",
        f"exit {proc.returncode}; declared failed {latency:.2f} s after the kill; robot_2 out of "
        f"the graph from t = {t:.3f} s (/world/robot_status, summary `robot_failures`), frozen "
        "after; the 3 others ran all 2000 steps; recorded lambda2 = the live robots' (1e-12); no "
        "process left",
    )


def _small_disk(tmp_path, mib):
    """A tmpfs of ``mib`` MiB (root only; skipped where mounting is not allowed)."""
    mnt = tmp_path / "disk"
    mnt.mkdir()
    r = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={mib}m", "tmpfs", str(mnt)], capture_output=True
    )
    if r.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs here: {r.stderr.decode().strip()}")
    return mnt


def test_a_disk_too_small_is_refused_before_any_process_starts(tmp_path, reliability):
    mnt = _small_disk(tmp_path, 2)
    try:
        r = subprocess.run(
            [sys.executable, "-m", "conn_maint.cli.main", "run", "--out", str(mnt / "run.mcap")],
            capture_output=True,
            text=True,
            timeout=60,
        )
    finally:
        subprocess.run(["umount", str(mnt)])
    assert (
        r.returncode == 2
        and "MiB are free on that file system" in r.stderr
        and "started" not in r.stderr
    )
    reliability(
        "output on a disk too small for the run",
        "a clear error before the mission starts",
        f"exit 2, `{r.stderr.strip().splitlines()[-1].replace(str(tmp_path), '<tmp>')}`, no "
        "process started",
    )


def _fill(path, leave: int) -> None:
    """Fill the disk of ``path`` up to ``leave`` bytes; the mission writes meanwhile, so the disk
    may be full before that (ENOSPC ends the filling, as intended)."""
    free = shutil.disk_usage(path.parent).free
    with open(path, "wb", buffering=0) as fh:
        try:
            fh.write(b"\0" * max(free - leave, 0))
        except OSError as e:
            if e.errno != errno.ENOSPC:
                raise


def test_disk_filling_up_mid_mission_stops_it_and_keeps_the_synced_record(tmp_path, reliability):
    mnt = _small_disk(tmp_path, 24)
    try:
        out = mnt / "run.mcap"
        proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "conn_maint.cli.main",
                "run",
                "--robots",
                "3",
                "--duration",
                "10",
                "--out",
                str(out),
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            cwd=tmp_path,
        )
        lines, pids = read_until(proc, "starting")
        end = time.monotonic() + 120
        growing = files.partial_path(out)
        while time.monotonic() < end and (
            not growing.exists() or growing.stat().st_size < 1 << 20
        ):
            time.sleep(
                0.1
            )  # until more than a second of sim time is synced (about 350 kB a second)
        _fill(mnt / "filler", leave=64 * 1024)  # less than one chunk of room
        _, rest = proc.communicate(timeout=120)
        err = "".join(lines) + rest
        assert proc.returncode not in (0, None) and "No space left on device" in err, err[-3000:]
        assert "monitor" in err.split("supervisor: error:")[-1]
        assert not any(alive(p) for p in pids.values())
        (mnt / "filler").unlink()
        rep = subprocess.run(
            [
                sys.executable,
                "-m",
                "conn_maint.cli.main",
                "report",
                str(growing),
                "--out",
                str(tmp_path / "rep"),
            ],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert rep.returncode == 0 and "was cut short" in rep.stderr, rep.stderr
        summ = json.loads((tmp_path / "rep" / "summary.json").read_text())
        assert summ["complete"] is False and summ["steps_recorded"] >= 1000
        # what the message promises is there: every step up to its "written whole" time
        written = float(re.search(r"up to t = ([0-9.]+) s written whole", err).group(1))
        assert written > 0 and summ["steps_recorded"] >= round(written / 1e-3), (written, summ)
        assert not out.exists()  # nothing truncated under the final name
    finally:
        subprocess.run(["umount", str(mnt)])
    reliability(
        "the disk fills up mid-mission",
        "the mission stops with a clear error; the record keeps what was synced",
        f"exit {proc.returncode}, the monitor says `No space left on device` and that sim time "
        f"up to t = {written:.3f} s was written whole; `report` recovers "
        f"{summ['steps_recorded']} steps and says it was cut short; no process left",
    )


def test_unwritable_output_fails_before_any_process_starts(tmp_path, reliability):
    r = subprocess.run(
        [sys.executable, "-m", "conn_maint.cli.main", "run", "--out", "/nonexistent-dir/run.mcap"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2 and "does not exist" in r.stderr and "started" not in r.stderr
    reliability(
        "output path in a missing directory",
        "a clear error before the mission starts",
        f"exit 2, `{r.stderr.strip().splitlines()[-1]}`, no process started",
    )
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    if os.access(ro, os.W_OK):
        pytest.skip(
            "running as a user who can write anywhere; the read-only case cannot be made here"
        )
    r = subprocess.run(
        [sys.executable, "-m", "conn_maint.cli.main", "run", "--out", str(ro / "x.mcap")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2 and "not writable" in r.stderr


BAD = [
    ("--robots", "1"),
    ("--p-fail", "1.5"),
    ("--noise-var", "-1"),
    ("--dt", "0"),
    ("--duration", "-1"),
    ("--obstacles", "-3"),
    ("--set", "radio.range=0"),
    ("--set", "radio.delta=1.0"),
    ("--set", "channel.scope=x"),
    ("--set", "radio.rnage=3"),
    ("--set", "dt=nan"),
    ("--set", "duration=inf"),
    ("--set", "robots=2.5"),
    ("--set", "init.spread=500"),
    ("--scenario", "/nonexistent.yaml"),
    ("--set", "control.lowpass=maybe"),
    ("--set", "estimator.gamma=5000"),
    ("--set", "radio.period=0.0015"),
    ("--set", "control.gain_cap=lots"),
    ("--set", "receiver.policy=retry"),
    ("--set", "obstacles.x_max=-100"),
    ("--set", "radio.delta=-0.5"),
    ("--set", "ros.robot_timeout=40"),
]


@pytest.mark.parametrize("verb", ["sim", "run", "sweep"])
def test_bad_configurations_exit_2_before_any_process_starts(verb, reliability):
    extra = ["--grid", "channel.p_fail=0"] if verb == "sweep" else []
    for args in BAD:
        r = subprocess.run(
            [sys.executable, "-m", "conn_maint.cli.main", verb, *extra, *args],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert r.returncode == 2, (verb, args, r.stderr)
        lines = [line for line in r.stderr.splitlines() if line.strip()]
        assert len(lines) == 1 and "error" in lines[0] and "Traceback" not in r.stderr, (
            verb,
            args,
            r.stderr,
        )
        assert "started" not in r.stderr
    reliability(
        f"{len(BAD)} bad configurations (`conn-maint {verb}`)",
        "exit 2 and one line naming the key, the "
        "value and what is allowed, before any process starts",
        f"all {len(BAD)}: exit 2, one line each",
    )


def run_node_alone(module: str, *ros_args: str):
    """``python -m conn_maint.ros.<module> --ros-args ...`` on a domain of its own (localhost), as
    every test that starts a node."""
    from conn_maint.processes.domains import DomainLease

    lease = DomainLease()
    try:
        return subprocess.run(
            [sys.executable, "-m", f"conn_maint.ros.{module}", "--ros-args", *ros_args],
            capture_output=True,
            text=True,
            timeout=60,
            env=dict(
                os.environ,
                ROS_DOMAIN_ID=str(lease.domain_id),
                ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
            ),
        )
    finally:
        lease.release()


def test_robot_with_an_id_outside_the_team_refuses_to_start(tmp_path, reliability):
    scen = tmp_path / "s.yaml"
    scen.write_text("robots: 3\n")
    r = run_node_alone(
        "robot_node", "-r", "__ns:=/robot_7", "-p", f"scenario_file:={scen}", "-p", "robot_id:=7"
    )
    assert r.returncode == 2
    assert "robot_id = 7: must be an integer in [0, 2] (the scenario has robots = 3)" in r.stderr
    reliability(
        "robot_node started with an id outside the scenario's team",
        "refuses to start with a clear message",
        "exit 2: `robot_id = 7: must be an integer in [0, 2] (the scenario has robots = 3)`",
    )


def test_node_with_parameters_contradicting_the_scenario_refuses_to_start(tmp_path, reliability):
    scen = tmp_path / "s.yaml"
    scen.write_text("robots: 3\n")
    r = run_node_alone("world_node", "-p", f"scenario_file:={scen}", "-p", "robots:=7")
    assert r.returncode == 2, r.stderr
    line = r.stderr.strip().splitlines()[-1]
    assert "robots = 7 contradicts the scenario file" in line and "robots = 3" in line
    reliability(
        "a node started with a robot count that contradicts the scenario",
        "refuses to start with a clear message",
        f"exit 2: `{line.split(': ', 2)[-1].replace(str(tmp_path), '<tmp>')}`",
    )


def test_the_relay_delivers_a_tick_whose_poses_hold_a_robot_declared_failed_still():
    """A robot killed after it sent tick k's packet, but declared failed by the world at an
    earlier tick: the world's poses of tick k hold it where it was declared (it stands still),
    its packet says where it went. The tick is delivered (the poses agree with every robot that
    is awaited), not dropped as another run's poses (which stalled the mission once in CI)."""
    from types import SimpleNamespace

    from conn_maint.core import channel
    from conn_maint.ros.relay_node import LockstepDelivery

    delivered, rejected = [], []
    relay = SimpleNamespace(
        declared_failed={2},
        in_graph=lambda k: [0, 1, 2],
        reject=rejected.append,
        deliver=lambda k, p, got: delivered.append((k, p)),
        ticks=SimpleNamespace(period=10),
    )
    d = LockstepDelivery(relay)
    d.next = 1940
    poses = np.array([[0.0, 0.0], [1.0, 0.0], [5.0, 5.0]])  # robot 2 held where it was declared
    for i, xy in enumerate([[0.0, 0.0], [1.0, 0.0], [5.5, 5.0]]):  # robot 2 moved on, then died
        packet = np.zeros(channel.PACKET)
        packet[channel.X :] = xy
        d.on_packet(i, 1940, packet)
    d.on_poses(1940, poses)
    assert rejected == [] and [k for k, _ in delivered] == [1940] and d.next == 1950
