"""ROS tooling around the mission: `make ros2` (the real ros2cli and ros2 launch in .venv, the
Jazzy interface packages no registry publishes, conn_maint in the venv's ament index) and the
launch file, run by the real `ros2 launch` on its own ROS_DOMAIN_ID with localhost discovery."""

import json
import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conn_maint.core import presets
from conn_maint.processes.domains import DomainLease
from conn_maint.recording import summary
from conn_maint.ros import graph_topics as gt
from conn_maint.ros import launch_plan, mission_start
from conn_maint.sim import batch

pytestmark = pytest.mark.timeout(600)

REPO = Path(__file__).resolve().parents[1]
VENV = Path(sys.prefix)


# -- without ROS: the launch plan and the start handshake ---------------------------------------


def test_the_launch_plan_starts_what_the_supervisor_starts(tmp_path):
    p = launch_plan.plan(
        {"robots": "3", "namespace": "team1", "out": str(tmp_path / "m.mcap"), "seed": "4"}
    )
    try:
        assert [x.name for x in p.processes] == [
            "core",
            "robot_0",
            "robot_1",
            "robot_2",
            "mission_start",
        ]
        assert p.core == "core" and p.cfg.robots == 3 and p.cfg.seed == 4
        robot = p.processes[2]
        assert robot.executable == "robot_node" and robot.arguments == []
        assert robot.ros_arguments[:2] == ["-r", "__ns:=/team1"]
        assert "robot_id:=1" in robot.ros_arguments and "__node:=robot_1" in robot.ros_arguments
        assert p.cfg == presets.load("reference", robots=3, seed=4)  # the preset, then the args
        assert "foxglove_port:=0" not in " ".join(p.processes[0].ros_arguments)
        scenario = next(a for a in robot.ros_arguments if a.startswith("scenario_file:="))
        assert Path(scenario.split(":=", 1)[1]).parent == p.rundir
    finally:
        import shutil

        shutil.rmtree(p.rundir)


def test_the_launch_asks_the_monitor_for_a_live_view(tmp_path):
    p = launch_plan.plan({"out": str(tmp_path / "m.mcap"), "foxglove": "0"})
    try:
        core = " ".join(p.processes[0].ros_arguments)
        assert "foxglove_port:=0" in core and "foxglove_host:=127.0.0.1" in core
        assert all("foxglove" not in " ".join(x.ros_arguments) for x in p.processes[1:])
    finally:
        import shutil

        shutil.rmtree(p.rundir)


@pytest.mark.parametrize(
    "args, says",
    [
        ({"mode": "fast"}, "mode:='fast'"),
        ({"robots": "five"}, "robots:='five'"),
        ({"preset": "nope"}, "nope"),
        ({"set": "channel.p_fial=0.1"}, "p_fial"),
        ({"out": ""}, "out:=''"),
        ({"foxglove": "http"}, "foxglove:='http'"),
        ({"rosbag2": "maybe"}, "'maybe': expected true or false"),
        ({"robots_per_process": "two"}, "robots_per_process:='two'"),
        ({"namespace": "team 1"}, "namespace 'team 1'"),
    ],
)
def test_a_bad_launch_argument_is_named(tmp_path, args, says):
    with pytest.raises((launch_plan.PlanError, KeyError)) as err:
        launch_plan.plan({"out": str(tmp_path / "m.mcap"), **args})
    assert says in str(err.value)


def test_a_refused_launch_makes_no_bag_folder(tmp_path):
    for bad in ({"mode": "fast"}, {"foxglove": "x"}, {"robots_per_process": "0"}):
        with pytest.raises(launch_plan.PlanError):
            launch_plan.plan({"out": str(tmp_path / "b"), "rosbag2": "true", **bad})
        assert not (tmp_path / "b").exists(), bad


def test_the_launch_refuses_to_grow_a_record_over_a_cut_one(tmp_path):
    (tmp_path / "m.mcap.partial").write_bytes(b"an earlier run's only record")
    with pytest.raises(launch_plan.PlanError, match="partial exists"):
        launch_plan.plan({"out": str(tmp_path / "m.mcap")})


def test_mission_start_waits_for_every_node_of_its_run_and_team():
    cfg = presets.load("reference", robots=2)
    s = mission_start.Starter(cfg, "run-a", "/team1")
    digest = gt.config_digest(cfg)
    for name in ("world", "relay", "monitor", "robot_0"):
        s.on_ready(gt.ready_data(f"/team1/{name}", "run-a", digest, "h:1"))
    s.on_ready(gt.ready_data("/team1/robot_1", "run-b", digest, "h:1"))  # another run's
    s.on_ready(gt.ready_data("/team2/robot_1", "run-a", digest, "h:1"))  # another team's
    assert not s.done() and s.missing() == ["/team1/robot_1"]
    s.on_ready(gt.ready_data("/team1/robot_1", "run-a", digest, "h:2"))
    assert s.done()
    s.on_ready(gt.ready_data("/team1/robot_0", "run-a", "0123456789ab", "h:3"))
    with pytest.raises(mission_start.StartError, match="another configuration"):
        s.done()


# -- with `make ros2` -----------------------------------------------------------------------------


def test_restated_interfaces_have_the_upstream_type_hashes(ros2):
    """ros_interfaces/ restates two Jazzy packages; a type hash differs if any field, type,
    constant or their order differs from the upstream definitions (recorded once from them)."""
    want = json.loads((REPO / "ros_interfaces" / "type_hashes.json").read_text())
    got = {}
    for pkg in ("tf2_msgs", "composition_interfaces"):
        for f in (VENV / "share" / pkg).glob("*/*.json"):
            for h in json.loads(f.read_text())["type_hashes"]:
                got[h["type_name"]] = h["hash_string"]
    assert {k: got.get(k) for k in want} == want


def test_ros2_finds_the_package_its_interfaces_and_executables(ros2, tmp_path):
    domain = 0  # nothing here joins a graph
    assert "conn_maint" in ros2(["pkg", "list"], domain).stdout.split()
    exes = ros2(["pkg", "executables", "conn_maint"], domain).stdout
    for exe in ("core_node", "robot_node", "mission_start"):
        assert f"conn_maint {exe}" in exes, exes
    shown = ros2(["interface", "show", "tf2_msgs/msg/TFMessage"], domain)
    assert "geometry_msgs/TransformStamped[] transforms" in shown.stdout, shown.stderr
    helped = ros2(["run", "conn_maint", "robot_node", "--help"], domain)
    assert helped.returncode == 0 and "robot_id" in helped.stdout, helped.stderr[-1000:]
    args = ros2(["launch", "conn_maint", "mission.launch.py", "--show-args"], domain)
    assert args.returncode == 0, args.stderr[-2000:]
    for name in launch_plan.ARGUMENTS:
        assert f"'{name}':" in args.stdout, name


def _launch(ros2, tmp_path, domain, *args):
    return subprocess.run(
        [str(VENV / "bin" / "ros2"), "launch", "conn_maint", "mission.launch.py", *args],
        env=ros2.env(domain),
        capture_output=True,
        text=True,
        timeout=400,
        cwd=tmp_path,
    )


def test_ros2_launch_runs_a_namespaced_mission_equal_to_the_batch(ros2, tmp_path):
    """... recorded as a rosbag2 folder (rosbag2:=true) that rosbags' rosbag2 Reader opens."""
    from rosbags.rosbag2 import Reader

    out = tmp_path / "team1" / "team1_0.mcap"
    with DomainLease() as lease:
        done = _launch(
            ros2,
            tmp_path,
            lease.domain_id,
            "robots:=3",
            "duration:=0.5",
            "namespace:=team1",
            "set:=radio.period=0.005 channel.p_fail=0.2",
            f"out:={tmp_path / 'team1'}",
            "rosbag2:=true",
        )
    log = done.stdout + done.stderr
    assert done.returncode == 0, log[-4000:]
    assert "complete; record" in log and out.exists() and not Path(f"{out}.partial").exists()
    assert "process has died" not in log or "Timeout (0:00:03)" in log, log[-3000:]
    cfg = presets.load(
        "reference",
        robots=3,
        duration=0.5,
        **{"radio.period": 0.005, "channel.p_fail": 0.2},
    )
    ref = batch.simulate(cfg, [cfg.seed], record_runs=[0], record_every=1).trace.arrays()
    rec = summary.series(out, cfg.robots, namespace="/team1")
    for key in ("positions", "lambda2"):
        np.testing.assert_allclose(rec[key], ref[key][:, 0], rtol=0, atol=1e-9, err_msg=key)
    ticks = slice(None, None, cfg.radio_steps)
    np.testing.assert_allclose(rec["estimates"], ref["estimates"][ticks, 0], rtol=0, atol=1e-9)
    with Reader(out.parent) as r:
        assert "/team1/monitor/lambda2" in {c.topic for c in r.connections}
        assert r.message_count == sum(1 for _ in r.messages())


def test_ros2_launch_of_an_impossible_mission_fails_and_says_why(ros2, tmp_path):
    (tmp_path / "m.mcap.partial").write_bytes(b"kept")
    with DomainLease() as lease:
        done = _launch(ros2, tmp_path, lease.domain_id, f"out:={tmp_path / 'm.mcap'}")
    assert done.returncode != 0 and "partial exists" in done.stdout + done.stderr
    assert (tmp_path / "m.mcap.partial").read_bytes() == b"kept"


def _launch_long(ros2, tmp_path, domain, out):
    """A 10-minute mission under ros2 launch in the background, in a session of its own (so a
    Ctrl-C reaches the whole group), its output merged on stdout."""
    return subprocess.Popen(
        [str(VENV / "bin" / "ros2"), "launch", "conn_maint", "mission.launch.py"]
        + ["robots:=2", "duration:=600", f"out:={out}"],
        env=ros2.env(domain),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        cwd=tmp_path,
        start_new_session=True,
    )


def test_ros2_launch_stopped_by_ctrl_c_leaves_the_record_partial(ros2, tmp_path):
    out = tmp_path / "m.mcap"
    with DomainLease() as lease:
        proc = _launch_long(ros2, tmp_path, lease.domain_id, out)
        seen = []
        for line in proc.stdout:
            seen.append(line)
            if "nodes ready" in line:
                break
        os.killpg(proc.pid, signal.SIGINT)  # as a terminal sends Ctrl-C
        rest, _ = proc.communicate(timeout=120)
    log = "".join(seen) + rest
    assert "nodes ready" in "".join(seen), log[-3000:]
    assert not out.exists() and Path(f"{out}.partial").exists(), log[-3000:]
    leftover = subprocess.run(["pgrep", "-s", str(proc.pid)], capture_output=True, text=True)
    assert leftover.stdout.strip() == "", log[-2000:]


def test_ros2_launch_whose_core_dies_exits_non_zero(ros2, tmp_path):
    out = tmp_path / "m.mcap"
    with DomainLease() as lease:
        proc = _launch_long(ros2, tmp_path, lease.domain_id, out)
        seen, core = [], None
        for line in proc.stdout:
            seen.append(line)
            m = re.search(r"\[core_node-\d+\]: process started with pid \[(\d+)\]", line)
            core = int(m.group(1)) if m else core
            if "nodes ready" in line:
                break
        assert core is not None, "".join(seen)[-3000:]
        os.kill(core, signal.SIGKILL)
        rest, _ = proc.communicate(timeout=120)
    log = "".join(seen) + rest
    assert proc.returncode != 0 and "ended with exit -9" in log, log[-3000:]
    assert not out.exists() and Path(f"{out}.partial").exists()
