"""A mission as ROS users address it: the whole team under one namespace (several teams in one
domain), ROS arguments handed to every node, node executables that say how to start them, and
robots started by hand with ROS arguments joining a mission's core.

Real processes; each run on its own leased ROS_DOMAIN_ID with localhost-only discovery."""

import json
import os
import subprocess
import sys

import pytest
from missions import alive, assert_equals_batch, child_pids

from conn_maint.processes.domains import DomainLease
from conn_maint.recording import bag, summary

pytestmark = pytest.mark.timeout(600)
RUN = [sys.executable, "-m", "conn_maint.cli.main", "run"]


def _topics(path) -> set[str]:
    return set(bag.channel_info(path))


def test_two_teams_in_one_domain_each_complete_equal_sim_and_record_only_their_own(
    tmp_path, reliability
):
    lease = DomainLease()  # one domain for both: only the namespaces keep the teams apart
    sets = {"robots": 3, "duration": 1.0, "radio.period": 0.01}
    runs = []
    try:
        for team, seed in (("team1", 1), ("team2", 2)):
            out = tmp_path / f"{team}.mcap"
            args = [*RUN, "--namespace", team, "--domain-id", str(lease.domain_id)]
            args += ["--seed", str(seed), "--json", "--out", str(out)]
            args += [x for k, v in sets.items() for x in ("--set", f"{k}={v}")]
            proc = subprocess.Popen(
                args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path
            )
            runs.append((team, seed, out, proc))
        done = [(*run, *run[-1].communicate(timeout=500)) for run in runs]
    finally:
        lease.release()
    for team, seed, out, proc, stdout, err in done:
        assert proc.returncode == 0, err[-3000:]
        assert not any(alive(p) for p in child_pids(err))
        s = json.loads(stdout)
        assert s["complete"] and s["equal_to_batch"] is True, s
        topics = _topics(out)
        assert f"/{team}/robot_0/telemetry" in topics and f"/{team}/world/poses" in topics
        other = "team2" if team == "team1" else "team1"
        assert not any(t.startswith(f"/{other}/") for t in topics), topics
        info = bag.read_run_info(out)
        assert info["metadata"]["namespace"] == f"/{team}"
        assert_equals_batch(out, {**sets, "seed": seed}, namespace=f"/{team}")
    reliability(
        "two missions in one ROS domain under two namespaces (--namespace team1 / team2)",
        "both complete; each records only its own team and equals sim for its own seed",
        "exit 0 twice; each MCAP holds only /<its team>/... (and the global /clock, "
        "/diagnostics); both equal the batch simulator (1e-9)",
    )


def test_ros_args_reach_every_node_and_config_keys_become_the_scenario(tmp_path):
    out = tmp_path / "run.mcap"
    proc = subprocess.run(
        [*RUN, "--robots", "2", "--duration", "0.2", "--json", "--out", str(out)]
        + ["--ros-args", "-r", "__ns:=/blue", "-p", "channel.p_fail:=0.25"]
        + ["--log-level", "warn", "-p", "use_sim_time:=false"],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    s = json.loads(proc.stdout)
    assert s["config"]["channel"]["p_fail"] == 0.25 and s["complete"]
    assert "/blue/robot_1/inbox" in _topics(out)
    # --log-level warn reached the nodes: their info lines are gone, their output is not
    assert "[robot_0] robot_0: stopped at step 200" in proc.stderr
    assert_equals_batch(
        out, {"robots": 2, "duration": 0.2, "channel.p_fail": 0.25}, namespace="/blue"
    )


@pytest.mark.parametrize(
    "ros_args, fragment",
    [
        (["-r", "__node:=x"], "keep their names"),
        (["-p", "run_id:=mine"], "set by the supervisor"),
        (["--bogus"], "not a ROS argument"),
        (["-r", "__ns:=/a b"], "namespace"),
        (["-p"], "needs a value"),
    ],
)
def test_ros_args_that_cannot_apply_to_a_mission_are_refused_up_front(ros_args, fragment):
    proc = subprocess.run(
        [*RUN, "--robots", "2", "--ros-args", *ros_args],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2 and fragment in proc.stderr, proc.stderr
    assert "started" not in proc.stderr


def test_ros_args_are_for_verbs_that_start_nodes_only():
    proc = subprocess.run(
        [sys.executable, "-m", "conn_maint.cli.main", "sim", "--ros-args", "-p", "x:=1"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2 and "only run starts nodes" in proc.stderr, proc.stderr


@pytest.mark.parametrize(
    "node", ["world_node", "relay_node", "monitor_node", "robot_node", "core_node"]
)
def test_node_executables_print_their_help(node):
    proc = subprocess.run(
        [sys.executable, "-m", f"conn_maint.ros.{node}", "--help"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith(f"usage: {node}") and "scenario_file" in proc.stdout
    assert ("robot_id" in proc.stdout) == (node == "robot_node")


def test_robots_started_by_hand_with_ros_args_join_a_namespaced_core(tmp_path, reliability):
    """The core part under a namespace; each robot started as ``robot_node --ros-args -r __ns:=...
    -p robot_id:=i -p scenario_file:=... -p run_id:=...``, as on another machine by hand."""
    lease = DomainLease(run_id="hand", core=False)  # the run's: the core part shares it
    sets = {"robots": 2, "duration": 0.5, "radio.period": 0.01}
    scenario = tmp_path / "scenario.yaml"
    import yaml

    from conn_maint.core import config

    scenario.write_text(yaml.safe_dump(config.load(None, sets).to_dict()))
    env = dict(
        os.environ, ROS_DOMAIN_ID=str(lease.domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST"
    )
    out = tmp_path / "core.mcap"
    core = subprocess.Popen(
        [*RUN, "--part", "core", "--scenario", str(scenario), "--namespace", "green"]
        + ["--run-id", "hand", "--domain-id", str(lease.domain_id), "--json", "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=tmp_path,
    )
    robots = [
        subprocess.Popen(
            [sys.executable, "-m", "conn_maint.ros.robot_node", "--ros-args"]
            + ["-r", "__ns:=/green", "-p", f"robot_id:={i}"]
            + ["-p", f"scenario_file:={scenario}", "-p", "run_id:=hand"],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        for i in range(2)
    ]
    try:
        stdout, err = core.communicate(timeout=400)
    finally:
        for r in robots:  # the core's end stops nobody started by hand: the test does
            if r.poll() is None:
                r.send_signal(2)
        said = [r.communicate(timeout=60)[0] for r in robots]
        lease.release()
    assert core.returncode == 0, err[-3000:]
    assert json.loads(stdout)["complete"]
    assert all("stopped at step 500" in text for text in said), said
    assert_equals_batch(out, sets, namespace="/green")
    reliability(
        "robots started by hand (robot_node --ros-args -r __ns:=/green -p robot_id:=i ...) "
        "beside a core part under --namespace green",
        "they join by run id and namespace; the mission equals sim",
        "core exit 0, complete; both robots ran to step 500; record = batch (1e-9)",
    )


def test_a_namespaced_recording_reads_back_by_its_own_names(tmp_path):
    out = tmp_path / "run.mcap"
    proc = subprocess.run(
        [*RUN, "--robots", "2", "--duration", "0.1", "--namespace", "red", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    s = summary.from_bag(out)
    assert s["complete"] and s["steps_recorded"] == 101
    echo = subprocess.run(
        [sys.executable, "-m", "conn_maint.cli.main", "echo", str(out), "/red/robot_1/telemetry"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert echo.returncode == 0 and "lambda2_estimate: " in echo.stdout, echo.stderr
