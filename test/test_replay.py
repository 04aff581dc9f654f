"""conn-maint replay: a recording republished and received back by an rclpy subscriber, same bytes,
same order."""

import subprocess
import sys
import time

import pytest

from conn_maint.recording import bag
from conn_maint.ros.supervisor import DomainLease

pytestmark = pytest.mark.timeout(300)
TOPICS = ["/world/poses", "/monitor/lambda2", "/robot_1/telemetry"]


def test_replay_round_trip(tmp_path):
    import rclpy
    from rclpy.node import Node

    from conn_maint.ros import replay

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
    chans = replay.channels(rec)
    lease = DomainLease()
    try:
        rclpy.init(domain_id=lease.domain_id)
        node = Node("replay_listener")
        got = {t: [] for t in TOPICS}
        for t in TOPICS:
            node.create_subscription(
                replay.message_class(chans[t][0]), t, got[t].append, chans[t][1], raw=True
            )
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
