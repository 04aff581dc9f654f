"""The distributed system end to end: real processes started by the supervisor, the bag opened
after.

Each run picks its own free ROS_DOMAIN_ID with localhost-only discovery, so these tests can run
twice at once on one machine.
"""

import json
import os
import re
import subprocess
import sys

import numpy as np
import pytest
from missions import alive, child_pids, read_until, start_mission

from conn_maint import files
from conn_maint.core import config, graph
from conn_maint.recording import bag, summary
from conn_maint.sim import batch

pytestmark = pytest.mark.timeout(600)


def run_mission(tmp_path, *args):
    out = tmp_path / "run.mcap"
    proc = subprocess.run(
        [sys.executable, "-m", "conn_maint.cli.main", "run", "--out", str(out), "--json", *args],
        capture_output=True,
        text=True,
        timeout=500,
        cwd=tmp_path,
    )
    return proc, out


def test_three_robot_mission(tmp_path):
    proc, out = run_mission(tmp_path, "--robots", "3", "--duration", "0.1")
    assert proc.returncode == 0, proc.stderr[-3000:]
    pids = child_pids(proc.stderr)
    assert len(pids) == 4 and not any(alive(p) for p in pids)  # the core and 3 robots
    s = json.loads(proc.stdout)
    steps = 100
    assert s["steps_recorded"] == s["steps_expected"] == steps + 1
    # the summary's radio counts are the relay's own last tally (its last diagnostics come after
    # the last tick's inboxes)
    tally = re.search(r"\[core\] relay: \{'delivered': (\d+), 'lost': (\d+)\}", proc.stderr)
    assert (s["radio"]["delivered"], s["radio"]["lost"]) == tuple(map(int, tally.groups()))
    # the disk the run asked for up front is a little above what its record took
    from conn_maint.recording import topics

    cfg3 = config.load(None, {"robots": 3, "duration": 0.1})
    body = topics.run_bytes(cfg3) - topics.RUN_BYTES_FIXED
    assert out.stat().st_size <= body < 2 * out.stat().st_size

    counts = {}
    by_topic = {}
    for topic, t_ns, msg in bag.read_messages(out):
        counts[topic] = counts.get(topic, 0) + 1
        if topic in ("/world/poses", "/monitor/lambda2"):
            by_topic.setdefault(topic, []).append((t_ns, msg))
    info = bag.read_run_info(out)
    assert config.from_dict(info["config"]).robots == 3
    reliable = ["/clock", "/world/poses", "/monitor/lambda2"] + [
        f"/robot_{i}/{k}" for i in range(3) for k in ("perception", "telemetry", "packet", "inbox")
    ]
    for topic in reliable:
        assert counts.get(topic) == steps + 1, topic
    # the radio is read best effort by relay and robots, but written reliable: the recorder, a
    # reliable reader, holds every radio message
    from mcap.reader import make_reader

    with open(out, "rb") as fh:
        meta = {m.name: m.metadata for m in make_reader(fh).iter_metadata()}
    assert meta["record_counts"]["complete"] == "true"
    assert json.loads(meta["record_counts"]["missing_reliable"]) == {}
    for i in range(3):
        for k in ("packet", "inbox"):
            assert counts.get(f"/robot_{i}/{k}") == steps + 1
    assert counts.get("/viz/markers", 0) >= 2
    # rosbags opens the same file as a ROS 2 bag, with every channel and its QoS
    from pathlib import Path

    from rosbags.highlevel import AnyReader

    with AnyReader([Path(out)]) as reader:
        conns = [c for c in reader.connections if c.topic == "/world/poses"]
        assert conns and conns[0].msgtype == "geometry_msgs/msg/PoseArray"
        q = conns[0].ext.offered_qos_profiles[0]  # rosbags parsed the QoS YAML as rosbag2 does
        assert (
            q.reliability.name == "RELIABLE" and q.history.name == "KEEP_LAST" and q.depth == 1000
        )
        # the robot status is latched, and recorded so: a replay republishes it transient local
        status = next(c for c in reader.connections if c.topic == "/world/robot_status")
        assert status.ext.offered_qos_profiles[0].durability.name == "TRANSIENT_LOCAL"
        radio = next(c for c in reader.connections if c.topic == "/robot_0/packet")
        # offered reliable (qos.RADIO_OUT); the relay and the robots read it best effort
        assert radio.ext.offered_qos_profiles[0].reliability.name == "RELIABLE"
        msgs = list(reader.messages(connections=conns))
        assert len(msgs) == steps + 1
        first = reader.deserialize(msgs[0][2], conns[0].msgtype)
        assert len(first.poses) == 3
        # the mission's own types, decoded by name from the schemas in the file
        inbox = next(c for c in reader.connections if c.topic == "/robot_1/inbox")
        assert inbox.msgtype == "conn_maint_interfaces/msg/Inbox"
        last = reader.deserialize(list(reader.messages(connections=[inbox]))[-1][2], inbox.msgtype)
        assert last.receiver == 1 and {e.sender for e in last.entries} <= {0, 2}
        assert all(e.arrived and e.seq == steps for e in last.entries)
    # the recorded true lambda2 is the lambda2 of the recorded poses, step by step
    cfg = config.from_dict(info["config"])
    for (t1, poses), (t2, l2) in zip(
        by_topic["/world/poses"], by_topic["/monitor/lambda2"], strict=True
    ):
        assert t1 == t2
        p = np.array([[q.position.x, q.position.y] for q in poses.poses])
        assert graph.lambda2(graph.weights(p, cfg.radio.range, cfg.sigma2)) == pytest.approx(
            l2.data, abs=1e-12
        )


EQUALITY_CASES = {
    "undisturbed": {},
    "p_fail=0.3,eta=0.5": {"channel.p_fail": 0.3, "channel.noise_var": 0.5},
    # the radio models and policies the relay and the robots split between them
    "burst,hold": {
        "channel.loss": "burst",
        "channel.p_fail": 0.3,
        "receiver.policy": "hold",
        "channel.noise_var": 0.2,
    },
    "delay,lqe,link": {
        "channel.delay": 3,
        "channel.delay_mode": "uniform",
        "channel.scope": "link",
        "channel.p_fail": 0.2,
        "channel.noise_var": 0.2,
        "receiver.policy": "lqe",
    },
    "distance,drop": {
        "channel.loss": "distance",
        "channel.p_fail": 0.1,
        "channel.loss_mid": 0.5,
        "receiver.policy": "drop",
        "channel.noise_var": 0.1,
    },
    # a radio slower than the integrator: each robot integrates 10 (or 25) steps between ticks
    "period=10dt": {"radio.period": 0.01},
    # world, relay and monitor a process each instead of composed: the same run
    "separate core,period=10dt,p_fail=0.3": {
        "ros.compose_core": False,
        "radio.period": 0.01,
        "channel.p_fail": 0.3,
    },
    # the readings of the failure model: the estimator on clean values; the agent's own corrupted
    # nu in its consensus inputs (each robot draws it as the relay draws its packet's)
    "reading clean,p_fail=0.3,eta=0.2": {
        "receiver.estimator_input": "clean",
        "channel.p_fail": 0.3,
        "channel.noise_var": 0.2,
    },
    "reading own,period=5dt,p_fail=0.2,eta=0.1": {
        "receiver.estimator_input": "own",
        "radio.period": 0.005,
        "channel.p_fail": 0.2,
        "channel.noise_var": 0.1,
    },
    "reading gradient_noise,period=5dt,p_fail=0.3,eta=0.5": {
        "receiver.estimator_input": "gradient_noise",
        "radio.period": 0.005,
        "channel.p_fail": 0.3,
        "channel.noise_var": 0.5,
    },
    "period=25dt,p_fail=0.3,eta=0.5,delay,hold": {
        "radio.period": 0.025,
        "channel.p_fail": 0.3,
        "channel.noise_var": 0.5,
        "channel.delay": 2,
        "receiver.policy": "hold",
    },
}


@pytest.mark.parametrize("case", list(EQUALITY_CASES))
def test_distributed_run_equals_batch_simulator(tmp_path, case):
    sets = {"robots": 5, "duration": 1.0, "dt": 0.001, **EQUALITY_CASES[case]}
    args = [x for k, v in sets.items() for x in ("--set", f"{k}={v}")]
    proc, out = run_mission(tmp_path, *args)
    assert proc.returncode == 0, proc.stderr[-3000:]
    s = json.loads(proc.stdout)
    assert s["mode"] == "lockstep" and s["equal_to_batch"] is True and s["complete"]
    cfg = config.load(None, sets)
    ref = batch.simulate(cfg, [cfg.seed], record_runs=[0], record_every=1).trace.arrays()
    ros = summary.series(out, 5)
    n = len(ref["t"])  # steps 0..steps, the final state included, in both
    assert len(ros["lambda2"]) == n == cfg.steps + 1
    # the true positions and lambda2 at every step, the robots' telemetry at every radio tick
    for key in ("positions", "lambda2"):
        np.testing.assert_allclose(ros[key], ref[key][:, 0], rtol=0, atol=1e-9, err_msg=key)
    ticks = slice(None, None, cfg.radio_steps)
    assert len(ros["t_tick"]) == cfg.steps // cfg.radio_steps + 1
    for key in ("estimates", "u_c", "u_c_filtered"):
        np.testing.assert_allclose(ros[key], ref[key][ticks, 0], rtol=0, atol=1e-9, err_msg=key)


def test_monitor_killed_leaves_a_readable_record(tmp_path, reliability):
    import signal
    import time

    proc, out = start_mission(tmp_path)
    lines, pids = read_until(proc, "starting")
    monitor_pid = pids["core"]  # the monitor, composed with the world and the relay
    time.sleep(25.0)  # well past the first second of sim time at lockstep speed
    os.kill(monitor_pid, signal.SIGKILL)
    _, rest = proc.communicate(timeout=60)
    err = "".join(lines) + rest
    assert proc.returncode != 0 and "monitor" in err.split("supervisor: error:")[-1], err[-2000:]
    assert not any(alive(p) for p in child_pids(err))
    rep = subprocess.run(
        [
            sys.executable,
            "-m",
            "conn_maint.cli.main",
            "report",
            str(files.partial_path(out)),
            "--out",
            str(tmp_path / "rep"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert rep.returncode == 0 and "was cut short" in rep.stderr, rep.stderr
    summ = json.loads((tmp_path / "rep" / "summary.json").read_text())
    assert (
        summ["complete"] is False and summ["steps_recorded"] >= 1000
    )  # at least the first full second
    assert not out.exists()  # the cut record stays under <out>.partial
    reliability(
        "monitor killed with SIGKILL (its process: world, relay and monitor composed)",
        "the MCAP so far is recoverable up to at most the last second of "
        "sim time; `conn-maint report` reads it and says it was cut short",
        f"supervisor exit {proc.returncode} naming the monitor; report recovered "
        f"{summ['steps_recorded']} "
        "steps and says `was cut short`",
    )
