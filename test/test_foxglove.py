"""The Foxglove live view (run --foxglove, replay --foxglove) read by a client written from the
protocol's specification (conn_maint.ros.foxglove_client: plain websockets), its messages equal to
the recording's; and the layout shipped in foxglove/."""

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from conn_maint.processes.domains import DomainLease
from conn_maint.recording import bag, summary
from conn_maint.ros import foxglove_client, layout
from conn_maint.ros import graph_topics as gt

pytestmark = pytest.mark.timeout(600)

REPO = Path(__file__).resolve().parents[1]
URL = re.compile(r"Foxglove live view on (ws://\S+)")


def start(tmp_path, *args):
    """conn-maint in the background (a replay with localhost-only discovery; run has its own)."""
    return subprocess.Popen(
        [sys.executable, "-m", "conn_maint.cli.main", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=tmp_path,
        env=dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST"),
    )


def url_of(proc) -> tuple[str, list[str]]:
    lines = []
    for line in proc.stderr:
        lines.append(line)
        m = URL.search(line)
        if m:
            return m.group(1), lines
    raise AssertionError("".join(lines)[-3000:])


def test_a_live_mission_is_served_as_it_is_recorded(tmp_path):
    proc = start(
        tmp_path, "run", "--robots", "2", "--duration", "8", "--out", "r.mcap", "--foxglove", "0"
    )
    try:
        url, _ = url_of(proc)
        want = ["/monitor/lambda2", "/tf", "/robot_1/telemetry", "/viz/markers"]
        got, channels = foxglove_client.receive(url, want, count=3)
    finally:
        _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err[-3000:]
    assert channels["/tf"]["schemaName"] == "tf2_msgs/msg/TFMessage"
    assert channels["/tf"]["encoding"] == "cdr" and channels["/tf"]["schemaEncoding"] == "ros2msg"
    # every message served is the recorded one: same bytes at the same log time
    recorded = {}
    for _, topic, t_ns, data in bag.scan_messages(tmp_path / "r.mcap", topics=want):
        recorded.setdefault(topic, {}).setdefault(t_ns, []).append(bytes(data))
    for topic, msgs in got.items():
        assert len(msgs) >= 3, topic
        for t_ns, payload in msgs:
            assert payload in recorded[topic][t_ns], (topic, t_ns)
    l2 = summary.series(tmp_path / "r.mcap", 2)["lambda2"]
    t_ns, payload = got["/monitor/lambda2"][0]
    decoded = bag.TYPESTORE.deserialize_cdr(payload, "std_msgs/msg/Float64").data
    assert decoded == l2[round(t_ns / 1e6)]


def test_a_replay_is_served(tmp_path):
    made = subprocess.run(
        [sys.executable, "-m", "conn_maint.cli.main", "sim", "--robots", "3", "--out", "s.mcap"]
        + ["--duration", "1"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert made.returncode == 0, made.stderr
    with DomainLease() as lease:
        proc = start(
            tmp_path, "replay", "s.mcap", "--loop", "--foxglove", "0", "--domain-id",
            str(lease.domain_id),
        )  # fmt: skip
        try:
            url, _ = url_of(proc)
            got, _ = foxglove_client.receive(url, ["/world/poses"], count=5)
        finally:
            proc.terminate()
            proc.communicate(timeout=60)
    recorded = {
        t: bytes(d) for _, _, t, d in bag.scan_messages(tmp_path / "s.mcap", ["/world/poses"])
    }
    assert len(got["/world/poses"]) >= 5
    assert all(recorded[t] == payload for t, payload in got["/world/poses"])


def test_a_bad_port_is_refused(tmp_path):
    done = subprocess.run(
        [sys.executable, "-m", "conn_maint.cli.main", "run", "--foxglove", "70000"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 2 and "a port is 0..65535" in done.stderr


def test_the_shipped_layout_is_the_generated_one_and_shows_mission_topics():
    shipped = (REPO / "foxglove" / "conn_maint_layout.json").read_text()
    assert shipped == layout.layout_json(), "regenerate: python -m conn_maint.ros.layout"
    text = json.dumps(json.loads(shipped))
    named = set(re.findall(r'"(/[\w/]+?)(?:\.[\w.]+)?"', text))
    mission = {"/" + t.name.lstrip("/") for t in gt.by_name(layout.ROBOTS).values()}
    assert named and named <= mission, sorted(named - mission)
    assert {"/viz/markers", "/robot_0/trail", "/monitor/lambda2"} <= named
