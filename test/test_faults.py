"""Faults injected for real: nodes killed, signals at any moment, bad outputs and parameters.

Each test starts its own mission (own ROS_DOMAIN_ID, localhost discovery) and checks by PID that no
process it started is left.
"""

import os
import signal
import subprocess
import sys
import time

import pytest

from conn_maint.recording import bag
from missions import alive, read_until, start_mission

pytestmark = pytest.mark.timeout(300)


@pytest.mark.parametrize("victim", ["relay", "world"])
def test_relay_or_world_killed_stops_the_mission_cleanly(tmp_path, victim, reliability):
    proc, out = start_mission(tmp_path)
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
    info = bag.read_run_info(out)
    assert info["status"]["complete"] is True  # the monitor finalised the file on its way out
    reliability(f"{victim} killed with SIGKILL mid-mission", "the supervisor stops the mission within seconds, "
                "says why, exits non-zero; the MCAP is complete up to that point",
                f"exit {proc.returncode} after {took:.1f} s naming `{victim} (pid ...) exit -9`; no process left; "
                "MCAP finalised")


@pytest.mark.parametrize("sig,code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_signal_during_startup_leaves_no_process(tmp_path, sig, code, reliability):
    proc, _ = start_mission(tmp_path)
    lines, pids = read_until(proc, r"started robot_2 pid")  # every child spawned, none ready yet
    proc.send_signal(sig)
    _, rest = proc.communicate(timeout=60)
    assert proc.returncode == code, "".join(lines) + rest
    assert len(pids) == 6 and not any(alive(p) for p in pids.values())
    reliability(f"{signal.Signals(sig).name} to the supervisor during start-up", f"every child gone, exit {code}",
                f"exit {proc.returncode}; all 6 children gone (checked by PID)")


@pytest.mark.parametrize("sig,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_mid_mission_stops_every_process_and_finalises_the_record(tmp_path, sig, code, reliability):
    proc, out = start_mission(tmp_path)
    lines, pids = read_until(proc, "starting")
    time.sleep(3.0)
    proc.send_signal(sig)
    _, rest = proc.communicate(timeout=60)
    err = "".join(lines) + rest
    assert proc.returncode == code, err[-3000:]
    assert len(pids) == 6 and not any(alive(p) for p in pids.values())
    assert f"{signal.Signals(sig).name} received" in err
    info = bag.read_run_info(out)
    assert info["status"]["complete"] is True and info["config"]["robots"] == 3  # the record is finalised
    reliability(f"{signal.Signals(sig).name} to the supervisor mid-mission",
                f"every child gone within 10 s, MCAP finalised, exit {code}",
                f"exit {proc.returncode}; no process left (checked by PID); MCAP complete")


def test_unwritable_output_fails_before_any_process_starts(tmp_path, reliability):
    r = subprocess.run([sys.executable, "-m", "conn_maint.cli.main", "run", "--out", "/nonexistent-dir/run.mcap"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "does not exist" in r.stderr and "started" not in r.stderr
    reliability("output path in a missing directory", "a clear error before the mission starts",
                f"exit 2, `{r.stderr.strip().splitlines()[-1]}`, no process started")
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    if os.access(ro, os.W_OK):
        pytest.skip("running as a user who can write anywhere; the read-only case cannot be made here")
    r = subprocess.run([sys.executable, "-m", "conn_maint.cli.main", "run", "--out", str(ro / "x.mcap")],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "not writable" in r.stderr


BAD = [("--robots", "1"), ("--p-fail", "1.5"), ("--noise-var", "-1"), ("--dt", "0"), ("--duration", "-1"),
       ("--obstacles", "-3"), ("--set", "radio.range=0"), ("--set", "radio.delta=1.0"), ("--set", "channel.scope=x"),
       ("--set", "radio.rnage=3"), ("--set", "dt=nan"), ("--set", "duration=inf"), ("--set", "robots=2.5"),
       ("--set", "init.spread=500"), ("--scenario", "/nonexistent.yaml"), ("--set", "control.lowpass=maybe"),
       ("--set", "estimator.k3=1"), ("--set", "channel.policy=retry"), ("--set", "obstacles.x_max=-100"),
       ("--set", "radio.delta=-0.5")]


@pytest.mark.parametrize("verb", ["sim", "run", "sweep"])
def test_bad_configurations_exit_2_before_any_process_starts(verb, reliability):
    extra = ["--grid", "seed=0"] if verb == "sweep" else []
    for args in BAD:
        r = subprocess.run([sys.executable, "-m", "conn_maint.cli.main", verb, *extra, *args], capture_output=True,
                           text=True, timeout=60)
        assert r.returncode == 2, (verb, args, r.stderr)
        lines = [line for line in r.stderr.splitlines() if line.strip()]
        assert len(lines) == 1 and "error" in lines[0] and "Traceback" not in r.stderr, (verb, args, r.stderr)
        assert "started" not in r.stderr
    reliability(f"{len(BAD)} bad configurations (`conn-maint {verb}`)", "exit 2 and one line naming the key, the "
                "value and what is allowed, before any process starts", f"all {len(BAD)}: exit 2, one line each")


def test_robot_with_an_id_outside_the_team_refuses_to_start(tmp_path, reliability):
    scen = tmp_path / "s.yaml"
    scen.write_text("robots: 3\n")
    from conn_maint.ros.supervisor import DomainLease
    lease = DomainLease()  # its own domain, like every test that starts a node
    try:
        r = subprocess.run([sys.executable, "-m", "conn_maint.ros.robot_node", "--ros-args", "-r", "__ns:=/robot_7",
                            "-p", f"scenario_file:={scen}", "-p", "robot_id:=7"], capture_output=True, text=True,
                           timeout=60, env=dict(os.environ, ROS_DOMAIN_ID=str(lease.domain_id),
                                                ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST"))
    finally:
        lease.release()
    assert r.returncode == 2
    assert "robot_id = 7: must be an integer in [0, 2] (the scenario has robots = 3)" in r.stderr
    reliability("robot_node started with an id outside the scenario's team", "refuses to start with a clear "
                "message", "exit 2: `robot_id = 7: must be an integer in [0, 2] (the scenario has robots = 3)`")
