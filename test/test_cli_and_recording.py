"""conn-maint sim end to end: JSON summary, exit code 2 on bad input, and the MCAP bag read
back."""

import json
import subprocess
import sys

import numpy as np
import pytest
from oracles import write_foreign_mcap

from conn_maint.core import config, graph
from conn_maint.recording import bag


def cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "conn_maint.cli.main", *args],
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_sim_json_summary():
    out = cli(
        "sim",
        "--duration",
        "0.2",
        "--seeds",
        "3",
        "--p-fail",
        "0.3",
        "--noise-var",
        "0.5",
        "--json",
    )
    assert out.returncode == 0, out.stderr
    s = json.loads(out.stdout)
    assert [r["seed"] for r in s["runs"]] == [0, 1, 2]
    assert s["p_disconnect"]["runs"] == 3 and len(s["p_disconnect"]["ci95"]) == 2
    assert s["config"]["channel"]["p_fail"] == 0.3


@pytest.mark.parametrize(
    "args,fragment",
    [
        (["--p-fail", "1.5"], "channel.p_fail = 1.5: must be [0.0, 1.0]"),
        (["--set", "radio.rnage=3"], "radio.rnage: unknown key"),
        (["--set", "channel.noise_var=-1"], "channel.noise_var = -1.0: must be >= 0.0"),
        (["--scenario", "/nonexistent/s.yaml"], "cannot be read"),
        (["--robots", "1"], "robots = 1: must be [2, 1000]"),
        (["--set", "init.spread=200"], "no connected initial placement"),
        (["--out", "/nonexistent-dir/x.mcap"], "does not exist"),
        (["--seeds", "0"], "must be >= 1"),
        (["--dt", "abc"], "invalid float value"),
    ],
)
def test_bad_input_exits_2_with_a_named_problem(args, fragment):
    out = cli("sim", "--duration", "0.05", *args)
    assert out.returncode == 2
    assert fragment in out.stderr
    assert "Traceback" not in out.stderr


def test_mcap_round_trip(tmp_path):
    path = tmp_path / "run.mcap"
    out = cli(
        "sim",
        "--duration",
        "0.3",
        "--p-fail",
        "0.2",
        "--seed",
        "4",
        "--record-every",
        "5",
        "--out",
        str(path),
        "--json",
    )
    assert out.returncode == 0, out.stderr
    summary = json.loads(out.stdout)
    info = bag.read_run_info(path)
    cfg = config.from_dict(info["config"]).validate()
    assert cfg.seed == 4 and cfg.channel.p_fail == 0.2
    assert config.from_dict(__import__("yaml").safe_load(info["scenario"])) == cfg

    by_topic = {}
    for topic, t_ns, msg in bag.read_messages(path):
        by_topic.setdefault(topic, []).append((t_ns, msg))
    n_steps = 300 // 5 + 1  # steps 0, 5, ..., 300: the final state is recorded too
    for topic in ["/clock", "/world/poses", "/monitor/lambda2"] + [
        f"/robot_{i}/telemetry" for i in range(5)
    ]:
        assert len(by_topic[topic]) == n_steps, topic
    # the recorded lambda2 is the lambda2 of the recorded poses, at every recorded step
    for (t1, poses), (t2, l2) in zip(
        by_topic["/world/poses"], by_topic["/monitor/lambda2"], strict=True
    ):
        assert t1 == t2 == poses.header.stamp.sec * 10**9 + poses.header.stamp.nanosec
        p = np.array([[q.position.x, q.position.y] for q in poses.poses])
        assert graph.lambda2(graph.weights(p, cfg.radio.range, cfg.sigma2)) == pytest.approx(
            l2.data, abs=1e-12
        )
    # the summary's minimum covers every step, the record only every 5th
    assert (
        summary["runs"][0]["min_lambda2"]
        <= min(m.data for _, m in by_topic["/monitor/lambda2"]) + 1e-12
    )
    # telemetry by field name (the mcap decoder reads the recorded conn_maint_interfaces schema);
    # a sim recording's sample holds one point, the position at the sample
    tel = by_topic["/robot_2/telemetry"][3][1]
    assert (tel.header.frame_id, tel.robot) == ("map", 2)
    assert by_topic["/robot_2/telemetry"][3][0] == by_topic["/world/poses"][3][0]
    pose = by_topic["/world/poses"][3][1].poses[2].position
    assert [(p.x, p.y) for p in tel.path] == [(pose.x, pose.y)]
    assert np.isfinite([tel.lambda2_estimate, tel.u_c.x, tel.u_c_filtered.y]).all()


def test_mcap_channels_are_ros2_profile(tmp_path):
    from mcap.reader import make_reader

    path = tmp_path / "r.mcap"
    assert cli("sim", "--duration", "0.02", "--robots", "3", "--out", str(path)).returncode == 0
    with open(path, "rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary.statistics.message_count > 0
    for ch in summary.channels.values():
        assert ch.message_encoding == "cdr"
        assert "reliability: reliable" in ch.metadata["offered_qos_profiles"]
        assert summary.schemas[ch.schema_id].encoding == "ros2msg"
    names = {s.name for s in summary.schemas.values()}
    assert {
        "geometry_msgs/msg/PoseArray",
        "std_msgs/msg/Float64",
        "conn_maint_interfaces/msg/Telemetry",
    } <= names


def test_not_a_conn_maint_bag(tmp_path):
    with pytest.raises(ValueError, match="not a conn_maint recording"):
        bag.read_run_info(write_foreign_mcap(tmp_path / "other.mcap"))


def test_a_recording_made_before_the_typed_messages_is_named_as_such(tmp_path):
    """Telemetry as sensor_msgs/JointState (the layout before conn_maint_interfaces): report and
    the summary say what the file is, in one line, instead of a traceback."""
    from conn_maint.core import config as cfgmod

    path = tmp_path / "old.mcap"
    cfg = cfgmod.Config().replace(robots=2)
    with bag.BagWriter(path) as w:
        w.add_run_info(cfg.to_json(), "robots: 2\n")
        w.add_topic("/robot_0/telemetry", "sensor_msgs/msg/JointState")
        msg = bag.msg(
            "sensor_msgs/msg/JointState",
            header=bag.header(0, "robot_0"),
            name=["lambda2_estimate"],
            position=np.array([1.0]),
            velocity=np.zeros(0),
            effort=np.zeros(0),
        )
        w.write("/robot_0/telemetry", msg, 0)
    out = cli("report", str(path), "--out", str(tmp_path / "rep"))
    assert out.returncode == 2, out.stderr
    assert "made before the mission's own message types" in out.stderr
    assert "Traceback" not in out.stderr and len(out.stderr.strip().splitlines()) == 1
