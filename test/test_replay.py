"""conn-maint replay: a recording republished and received back by an rclpy subscriber, same bytes,
same order."""

import os
import subprocess
import sys
import time

import pytest

from conn_maint.processes.domains import DomainLease
from conn_maint.recording import bag

pytestmark = pytest.mark.timeout(300)
TOPICS = ["/world/poses", "/monitor/lambda2", "/robot_1/telemetry"]


def test_replay_round_trip(tmp_path):
    import rclpy
    from rclpy.node import Node

    from conn_maint.ros import dds, replay

    rec = tmp_path / "r.mcap"
    assert (
        subprocess.run(
            [
                sys.executable,
                "-m",
                "conn_maint.cli.main",
                "sim",
                "--duration",
                "0.2",
                "--record-every",
                "2",
                "--out",
                str(rec),
            ],
            capture_output=True,
        ).returncode
        == 0
    )
    expected = {t: [] for t in TOPICS}
    for _schema, topic, _t, data in bag.scan_messages(rec, topics=TOPICS):
        expected[topic].append(bytes(data))
    chans, skipped = replay.channels(rec)
    assert skipped == {}
    lease = DomainLease()
    # the missions' transport (ros/dds.py) on both sides: with Fast DDS's default shared memory the
    # listener missed the player's writers for the whole run one time in a full suite
    saved = dict(os.environ)
    os.environ.update(dds.write_profile(tmp_path, 2, 1, localhost=True))
    try:
        rclpy.init(domain_id=lease.domain_id)
        node = Node("replay_listener")
        got = {t: [] for t in TOPICS}
        for t in TOPICS:
            node.create_subscription(chans[t][0], t, got[t].append, chans[t][1], raw=True)
        # --delay: the listener must also have matched the player; on a loaded machine that takes a
        # while
        proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "conn_maint.cli.main",
                "replay",
                str(rec),
                "--rate",
                "2",
                "--topics",
                *TOPICS,
                "--wait-for-subscribers",
                "30",
                "--delay",
                "3",
                "--domain-id",
                str(lease.domain_id),
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        end = time.monotonic() + 120
        while time.monotonic() < end and any(len(got[t]) < len(expected[t]) for t in TOPICS):
            rclpy.spin_once(node, timeout_sec=0.05)
        _, err = proc.communicate(timeout=60)
        assert proc.returncode == 0, err
        for t in TOPICS:
            assert got[t] == expected[t], t  # same messages, same order
        node.destroy_node()
    finally:
        rclpy.try_shutdown()
        lease.release()
        os.environ.clear()
        os.environ.update(saved)


def test_replay_refuses_unknown_topics(tmp_path):
    rec = tmp_path / "r.mcap"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "conn_maint.cli.main",
            "sim",
            "--duration",
            "0.02",
            "--out",
            str(rec),
        ],
        capture_output=True,
    )
    r = subprocess.run(
        [sys.executable, "-m", "conn_maint.cli.main", "replay", str(rec), "--topics", "/nope"],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2 and "no topic /nope" in r.stderr


def test_message_types_by_either_name_and_unknown_ones(tmp_path):
    from geometry_msgs.msg import PoseArray

    from conn_maint.ros import replay

    assert replay.message_class("geometry_msgs/msg/PoseArray") is PoseArray
    assert replay.message_class("geometry_msgs/PoseArray") is PoseArray  # as mcap_ros2 names it
    for bad in ("nope_msgs/msg/Thing", "geometry_msgs/msg/Nope", "PoseArray", "a/srv/B"):
        with pytest.raises(ValueError):
            replay.message_class(bad)


def _foreign(path):
    """An MCAP written by another tool (mcap_ros2): /chatter std_msgs/String, and /odd in an
    encoding that is not CDR; no metadata of ours."""
    from mcap_ros2.writer import Writer

    with open(path, "wb") as fh:
        w = Writer(fh)
        schema = w.register_msgdef("std_msgs/String", "string data")
        for i in range(5):
            w.write_message("/chatter", schema, {"data": f"hi {i}"}, log_time=i, publish_time=i)
        w.finish()
    return path


@pytest.mark.parametrize("verb", ["report", "replay", "echo"])
def test_a_recording_made_by_another_tool_gets_a_clear_answer(tmp_path, verb, reliability):
    rec = _foreign(tmp_path / "other.mcap")
    args = {
        "report": ["--out", str(tmp_path / "rep")],
        "replay": ["--rate", "0", "--delay", "0"],
        "echo": ["/chatter"],
    }[verb]
    r = subprocess.run(
        [sys.executable, "-m", "conn_maint.cli.main", verb, str(rec), *args],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert "Traceback" not in r.stderr and "unpack" not in r.stderr, r.stderr
    if verb == "report":
        assert r.returncode == 2 and "not a conn_maint recording" in r.stderr
    elif verb == "replay":  # any ROS 2 bag replays: its types come from this environment
        assert r.returncode == 0 and "published 5 messages" in r.stderr, r.stderr
    else:
        assert r.returncode == 0 and "data: hi 0" in r.stdout, r.stderr
    reliability(
        f"`conn-maint {verb}` on an MCAP written by another tool (std_msgs/String, no metadata)",
        "a clear answer, no traceback",
        f"exit {r.returncode}: `{(r.stderr.strip().splitlines() or [''])[-1][:100]}`",
    )


def _cut(tmp_path):
    """A distributed run's record, cut at 60 % (its chunks before the cut are whole)."""
    rec = tmp_path / "run.mcap"
    r = subprocess.run(
        [sys.executable, "-m", "conn_maint.cli.main", "run", "--robots", "2"]
        + ["--duration", "1.5", "--out", str(rec)],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=tmp_path,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    data = rec.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) * 6 // 10])
    return cut


def test_echo_report_and_replay_read_a_cut_recording_alike(tmp_path, reliability):
    cut = _cut(tmp_path)
    said = {}
    for verb, args in (
        ("echo", ["/monitor/lambda2", "--count", "2"]),
        ("report", ["--out", str(tmp_path / "rep")]),
        ("replay", ["--rate", "0", "--delay", "0", "--topics", "/monitor/lambda2"]),
    ):
        r = subprocess.run(
            [sys.executable, "-m", "conn_maint.cli.main", verb, str(cut), *args],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert "(None)" not in r.stderr, r.stderr
        said[verb] = (r.returncode, r.stderr.strip().splitlines()[0])
    assert "truncated (cut while being written" in said["echo"][1], said
    assert said["report"][0] == 0 and "cut short" in said["report"][1], said
    assert said["replay"][0] == 0 and "replaying it up to the cut" in said["replay"][1], said
    reliability(
        "echo, report and replay on a recording cut at 60 %",
        "each reads it up to the cut and says so (the cause, never 'None')",
        "; ".join(f"{v}: exit {code}" for v, (code, _) in said.items()),
    )


@pytest.mark.parametrize("flag, value", [("--rate", "nan"), ("--rate", "inf"), ("--start", "nan")])
def test_replay_refuses_non_finite_rates_and_times(tmp_path, flag, value):
    rec = tmp_path / "r.mcap"
    made = subprocess.run(
        [
            sys.executable,
            "-m",
            "conn_maint.cli.main",
            "sim",
            "--duration",
            "0.02",
            "--out",
            str(rec),
        ],
        capture_output=True,
    )
    assert made.returncode == 0
    r = subprocess.run(
        [sys.executable, "-m", "conn_maint.cli.main", "replay", str(rec), flag, value],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2 and f"{flag} {float(value)}: must be a finite" in r.stderr, r.stderr
