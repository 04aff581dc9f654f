"""Helpers for tests that start real missions: start one, follow its start-up, check PIDs."""

import os
import re
import subprocess
import sys
import time
from pathlib import Path

ROGUE = Path(__file__).with_name("rogue.py")


def start_mission(tmp_path, *args, robots="3", duration="60"):
    """``conn-maint run`` in the background; returns (process, the MCAP path)."""
    out = tmp_path / "run.mcap"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "conn_maint.cli.main",
            "run",
            "--robots",
            robots,
            "--duration",
            duration,
            "--out",
            str(out),
            *args,
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=tmp_path,
    )
    return proc, out


def read_until(proc, pattern, timeout=120):
    """Read the supervisor's stderr until a line matches; returns (lines, {child name: pid})."""
    lines, pids = [], {}
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        line = proc.stderr.readline()
        if not line:
            break
        lines.append(line)
        m = re.search(r"started (\S+) pid (\d+)", line)
        if m:
            pids[m.group(1)] = int(m.group(2))
        if re.search(pattern, line):
            break
    return lines, pids


def child_pids(stderr):
    return [int(p) for p in re.findall(r"supervisor: started \S+ pid (\d+)", stderr)]


def alive(pid):
    """True if ``pid`` is still one of our processes (a reused PID of another program does not
    count)."""
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as fh:
            return b"conn_maint" in fh.read()
    except OSError:
        return False


def start_rogue(lines, robots, dt, *args):
    """test/rogue.py in the domain the supervisor printed in ``lines`` (localhost only), told the
    run's id (it is not secret: the supervisor prints it)."""
    domain = re.search(r"ROS_DOMAIN_ID=(\d+)", "".join(lines)).group(1)
    run_id = re.search(r"run id (\S+)", "".join(lines)).group(1)
    env = dict(
        os.environ,
        ROS_DOMAIN_ID=domain,
        ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
        PYTHONPATH=os.pathsep.join([str(ROGUE.parent.parent), os.environ.get("PYTHONPATH", "")]),
    )
    return subprocess.Popen(
        [sys.executable, str(ROGUE), robots, dt, run_id, *args],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


def assert_equals_batch(out, sets: dict, namespace: str = "/"):
    """The recording ``out`` equals the batch simulator's run of the scenario ``sets`` (dotted keys
    over the built-in defaults) to 1e-9: positions and the true lambda2 at every step, the robots'
    telemetry at every radio tick."""
    import numpy as np

    from conn_maint.core import config
    from conn_maint.recording import summary
    from conn_maint.sim import batch

    cfg = config.load(None, sets)
    ref = batch.simulate(cfg, [cfg.seed], record_runs=[0], record_every=1).trace.arrays()
    ros = summary.series(out, cfg.robots, namespace=namespace)
    assert len(ros["lambda2"]) == cfg.steps + 1
    for key in ("positions", "lambda2"):
        np.testing.assert_allclose(ros[key], ref[key][:, 0], rtol=0, atol=1e-9, err_msg=key)
    ticks = slice(None, None, cfg.radio_steps)
    for key in ("estimates", "u_c", "u_c_filtered"):
        np.testing.assert_allclose(ros[key], ref[key][ticks, 0], rtol=0, atol=1e-9, err_msg=key)
