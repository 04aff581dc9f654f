"""The real ROS 2 Jazzy command line (ros2cli 0.32.2) against a live mission and against a replay,
as a ROS user inspects them: `.venv/bin/ros2` as `make ros2` installs it, in a plain environment
(the ``ros2`` fixture of conftest.py; it skips without `make ros2`, except under CI=true)."""

import re
import signal
import subprocess
import sys
import time

import pytest
from missions import alive, read_until, start_mission

from conn_maint.processes.domains import DomainLease

pytestmark = pytest.mark.timeout(900)

# what a user needs to watch a mission: every topic of a 2-robot run (one robot's stand for both)
ROBOT_TOPICS = ("perception", "packet", "inbox", "telemetry")
REQUIRED = [
    "/clock",
    "/world/poses",
    "/world/robot_status",
    "/diagnostics",
    "/monitor/lambda2",
    "/monitor/progress",
    "/viz/markers",
    "/conn_maint/ready",
    "/conn_maint/start",
    *[f"/robot_0/{k}" for k in ROBOT_TOPICS],
]


DISCOVER = ["--no-daemon", "--spin-time", "5"]


def echo_once(ros2, topics, domain, parallel=6, types=None) -> dict[str, str]:
    """``ros2 topic echo --once`` of each topic, a few at a time (each is a Python process); with
    ``types`` (topic -> type) each is given its type, as a user does when the publisher may not
    be discovered within the spin time. Every process started is ended, also on a failure."""
    out = {}
    for at in range(0, len(topics), parallel):
        procs = {}
        try:
            for t in topics[at : at + parallel]:
                typed = [types[t]] if types else []
                procs[t] = ros2.popen(["topic", "echo", "--once", *DISCOVER, t, *typed], domain)
            for t, p in procs.items():
                try:
                    stdout, stderr = p.communicate(timeout=60)
                except subprocess.TimeoutExpired:
                    p.kill()
                    stdout, stderr = p.communicate()
                out[t] = stdout
                assert p.returncode == 0 and stdout.strip().endswith("---"), (t, stderr[-500:])
        finally:
            for p in procs.values():
                if p.poll() is None:
                    p.kill()
                    p.communicate()
    return out


def test_ros2cli_inspects_a_live_mission(tmp_path, ros2):
    proc, out = start_mission(
        tmp_path, "--realtime", "--set", "radio.period=0.01", robots="2", duration="120"
    )
    try:
        lines, pids = read_until(proc, "starting")
        domain = int(re.search(r"ROS_DOMAIN_ID=(\d+)", "".join(lines)).group(1))
        nodes = ros2(["node", "list", *DISCOVER], domain)
        assert set(nodes.stdout.split()) >= {
            "/world",
            "/relay",
            "/monitor",
            "/robot_0",
            "/robot_1",
        }, nodes.stdout
        listed = ros2(["topic", "list", "-t", *DISCOVER], domain).stdout
        for topic in REQUIRED:
            assert re.search(rf"^{re.escape(topic)} \[\w+/msg/\w+\]$", listed, re.M), topic
        assert "/robot_0/inbox [conn_maint_interfaces/msg/Inbox]" in listed
        assert "JointState" not in listed  # every robot topic is of the mission's own types
        shown = echo_once(ros2, REQUIRED, domain)
        assert 'level: "\\0"' in shown["/world/robot_status"]  # latched: a late echo gets it
        packet = shown["/robot_0/packet"]  # by field name, as ros2 topic echo prints them
        assert "run_id: run-" in packet and "robot: 0" in packet and "nu: " in packet
        assert "lambda2_estimate: " in shown["/robot_0/telemetry"]
        hz = ros2.popen(["topic", "hz", "-s", "/world/poses"], domain)
        time.sleep(10)
        hz.send_signal(signal.SIGINT)
        rates = [float(x) for x in re.findall(r"average rate: ([\d.]+)", hz.communicate(30)[0])]
        # a tick every 10 ms of sim time, the rate ros2 topic hz sees on /clock
        assert rates and rates[-1] == pytest.approx(100.0, rel=0.05), rates
        # --timeout: ros2 param waits 1 s for the node by default, too short to discover it here
        # (failed 2 runs of 3); --no-daemon: a daemon would outlive the test
        wait = ["--no-daemon", "--timeout", "10"]
        d = ros2(["param", "describe", "/world", "channel.p_fail", *wait], domain)
        described = d.stdout
        assert "Read only: true" in described and "[0.0, 1.0]" in described, (d.stdout, d.stderr)
        refused = ros2(["param", "set", "/world", "channel.p_fail", "0.5", *wait], domain)
        assert "read-only" in refused.stdout + refused.stderr
    finally:
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=120)
    assert proc.returncode == 130
    assert not any(alive(p) for p in pids.values())


def test_ros2_topic_echo_of_a_replay_matches_conn_maint_echo(tmp_path, ros2):
    rec = tmp_path / "rec.mcap"
    made = subprocess.run(
        [sys.executable, "-m", "conn_maint.cli.main", "run", "--robots", "2"]
        + ["--duration", "0.2", "--set", "radio.period=0.01", "--out", str(rec)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert made.returncode == 0, made.stderr[-2000:]
    lease = DomainLease()
    types = {
        "/world/robot_status": "diagnostic_msgs/msg/DiagnosticArray",
        "/robot_1/telemetry": "conn_maint_interfaces/msg/Telemetry",
        "/robot_0/inbox": "conn_maint_interfaces/msg/Inbox",
        "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
    }
    topics = list(types)
    replay = subprocess.Popen(
        [sys.executable, "-m", "conn_maint.cli.main", "replay", str(rec), "--loop"]
        + ["--rate", "0.05", "--domain-id", str(lease.domain_id), "--topics", *topics],
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        time.sleep(3.0)  # the replay is running before the late subscribers join
        # typed: the type from discovery within the spin time failed once in CI ("could not
        # determine the type"); the loop brings every message round again, latched or not
        shown = echo_once(ros2, topics, lease.domain_id, parallel=4, types=types)
    finally:
        replay.send_signal(signal.SIGINT)
        replay.communicate(timeout=60)
        lease.release()
    for topic in topics:
        ours = subprocess.run(
            [sys.executable, "-m", "conn_maint.cli.main", "echo", str(rec), topic]
            + ["--first", "0", "--count", "100000"],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert ours.returncode == 0, ours.stderr
        blocks = [b.strip() for b in ours.stdout.split("---") if b.strip()]
        theirs = shown[topic].split("---")[0].strip()
        # the message ros2 topic echo got is one of the recording's, shown the same way
        assert theirs in blocks, f"{topic}:\n{theirs}\n--- ours, first:\n{blocks[0]}"


def test_ros2_interface_show_lists_the_mission_messages(ros2):
    listed = ros2(["interface", "package", "conn_maint_interfaces"], 0)
    assert listed.returncode == 0, listed.stderr
    assert set(listed.stdout.split()) == {
        f"conn_maint_interfaces/msg/{m}"
        for m in ("Inbox", "InboxEntry", "Packet", "Perception", "Progress", "Telemetry")
    }
    shown = ros2(["interface", "show", "conn_maint_interfaces/msg/Inbox"], 0)
    assert shown.returncode == 0, shown.stderr
    # the definition as installed, comments and all, the entry type expanded
    assert "# What the radio (the relay node) delivers to robot i" in shown.stdout
    assert "InboxEntry[] entries" in shown.stdout and "bool arrived" in shown.stdout
