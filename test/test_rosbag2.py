"""Recordings as rosbag2 folders (--rosbag2): the layout `ros2 bag record -s mcap` makes, opened
by rosbags' rosbag2 Reader (an independent reader of the format), and by conn-maint's own
readers; the folder is made new, never written into."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import Reader

from conn_maint import files
from conn_maint.processes.domains import DomainLease
from conn_maint.recording import bag, rosbag2, summary

pytestmark = pytest.mark.timeout(600)


def conn_maint(*args, cwd):
    return subprocess.run(
        [sys.executable, "-m", "conn_maint.cli.main", *args],
        capture_output=True,
        text=True,
        timeout=500,
        cwd=cwd,
    )


@pytest.fixture(scope="module")
def sim_bag(tmp_path_factory):
    where = tmp_path_factory.mktemp("bags")
    done = conn_maint(
        "sim", "--robots", "3", "--duration", "1", "--out", "b.mcap", "--rosbag2", "--json",
        cwd=where,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
    return where / "b", json.loads(done.stdout)


def test_the_layout_is_ros2_bag_records(sim_bag):
    folder, s = sim_bag
    assert sorted(p.name for p in folder.iterdir()) == ["b_0.mcap", "metadata.yaml"]
    assert s["records"][0]["bag"] == "b" and s["records"][0]["path"] == "b/b_0.mcap"
    info = yaml.safe_load((folder / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["relative_file_paths"] == ["b_0.mcap"] and info["ros_distro"] == "jazzy"
    assert "&id" not in (folder / "metadata.yaml").read_text()  # no YAML anchors


def test_rosbags_rosbag2_reader_reads_every_message_as_written(sim_bag):
    folder, _ = sim_bag
    counts = {}
    for _, topic, _, _ in bag.scan_messages(folder / "b_0.mcap"):
        counts[topic] = counts.get(topic, 0) + 1
    with Reader(folder) as r:
        assert {c.topic: c.msgcount for c in r.connections} == counts
        assert r.message_count == sum(counts.values())
        read = {}
        for c, _, _ in r.messages():
            read[c.topic] = read.get(c.topic, 0) + 1
        assert read == counts
        qos = next(c for c in r.connections if c.topic == "/monitor/lambda2").ext
        assert qos.serialization_format == "cdr" and len(qos.offered_qos_profiles) == 1
    with AnyReader([folder]) as r:
        con = [c for c in r.connections if c.topic == "/monitor/lambda2"]
        values = [r.deserialize(raw, c.msgtype).data for c, _, raw in r.messages(connections=con)]
    want = summary.series(folder / "b_0.mcap", 3)["lambda2"]
    assert values == pytest.approx(list(want), abs=0)


def test_the_type_hashes_are_those_rosidl_computed(sim_bag):
    """Each topic's type_description_hash equals the hash rosidl wrote for the installed type."""
    folder, _ = sim_bag
    info = yaml.safe_load((folder / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    checked = 0
    for t in info["topics_with_message_count"]:
        meta = t["topic_metadata"]
        pkg, kind, name = meta["type"].split("/")
        desc = Path(sys.prefix) / "share" / pkg / kind / f"{name}.json"
        if desc.exists():
            hashes = json.loads(desc.read_text())["type_hashes"]
            assert meta["type_description_hash"] == hashes[0]["hash_string"], meta["type"]
            checked += 1
    assert checked == len(info["topics_with_message_count"])


def test_conn_maint_readers_take_the_folder(sim_bag, tmp_path):
    folder, _ = sim_bag
    echoed = conn_maint("echo", str(folder), "/monitor/lambda2", cwd=tmp_path)
    assert echoed.returncode == 0 and echoed.stdout.startswith("data: "), echoed.stderr
    rep = conn_maint("report", str(folder), "--out", str(tmp_path / "rep"), cwd=tmp_path)
    assert rep.returncode == 0 and (tmp_path / "rep" / "index.html").exists(), rep.stderr
    assert bag.read_run_info(folder)["metadata"]["config_json"]
    with DomainLease() as lease:
        played = subprocess.run(
            [sys.executable, "-m", "conn_maint.cli.main", "replay", str(folder), "--rate", "0"]
            + ["--domain-id", str(lease.domain_id), "--delay", "0"],
            capture_output=True,
            text=True,
            timeout=300,
            cwd=tmp_path,
            env=dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST"),
        )
    assert played.returncode == 0 and "published 606 messages" in played.stderr, played.stderr


def test_an_existing_folder_or_link_is_refused_and_left_as_it_was(tmp_path):
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / "mine.txt").write_text("kept")
    target = tmp_path / "elsewhere"
    target.mkdir()
    (tmp_path / "c").symlink_to(target)  # a planted link where the folder would be made
    for name in ("b", "c"):
        done = conn_maint("sim", "--duration", "0.1", "--out", name, "--rosbag2", cwd=tmp_path)
        assert done.returncode == 2 and f"{name} exists" in done.stderr, done.stderr
    assert os.listdir(tmp_path / "b") == ["mine.txt"] and os.listdir(target) == []


def test_a_refused_run_leaves_no_empty_folder(tmp_path):
    done = conn_maint(
        "sim", "--duration", "0.1", "--out", "b", "--rosbag2", "--summary-out", "b/b_0.mcap",
        cwd=tmp_path,
    )  # fmt: skip
    assert done.returncode == 2 and not (tmp_path / "b").exists(), done.stderr


def test_a_folder_of_a_record_that_did_not_finish_reads_as_cut(tmp_path, sim_bag):
    folder, _ = sim_bag
    cut = tmp_path / "cut"
    cut.mkdir()
    data = (folder / "b_0.mcap").read_bytes()
    (cut / "cut_0.mcap.partial").write_bytes(data[: len(data) // 2])
    assert rosbag2.record_file(cut) == cut / "cut_0.mcap.partial"
    assert bag.check(cut).verdict() == "truncated"
    (tmp_path / "empty").mkdir()
    with pytest.raises(files.InputFileError, match="not a recording"):
        rosbag2.record_file(tmp_path / "empty")


def test_a_mission_records_a_bag_folder_with_tf_and_trails(tmp_path):
    done = conn_maint(
        "run", "--robots", "2", "--duration", "0.5", "--out", "m", "--rosbag2", "--json",
        "--namespace", "team1", "--set", "ros.trail_points=4", cwd=tmp_path,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    s = json.loads(done.stdout)
    assert s["bag"] == "m" and s["record"].endswith("m/m_0.mcap") and s["complete"]
    with Reader(tmp_path / "m") as r:
        topics = {c.topic for c in r.connections}
        assert {"/team1/monitor/lambda2", "/team1/robot_0/inbox", "/team1/tf"} <= topics
        assert r.message_count == sum(1 for _ in r.messages())
    # tf: map -> team1/robot_i where the world had the robot; trails: its last 4 of those
    poses = summary.series(tmp_path / "m", 2, namespace="/team1")["positions"]
    every = s["config"]["ros"]["viz_every"]
    seen = {"tf": [], 0: [], 1: []}
    for topic, t_ns, m in bag.read_messages(tmp_path / "m"):
        if topic == "/team1/tf":
            seen["tf"].append((t_ns, m))
        elif topic.endswith("/trail"):
            seen[int(topic.split("/")[2].split("_")[1])].append(m)
    assert len(seen["tf"]) == len(seen[0]) == 500 // every + 1
    for n, (t_ns, m) in enumerate(seen["tf"]):
        k = round(t_ns / 1e6)  # dt = 1 ms
        assert k == n * every
        assert [t.child_frame_id for t in m.transforms] == ["team1/robot_0", "team1/robot_1"]
        assert all(t.header.frame_id == "map" for t in m.transforms)
        for i, t in enumerate(m.transforms):
            assert (t.transform.translation.x, t.transform.translation.y) == tuple(poses[k, i])
            trail = seen[i][n].poses
            assert len(trail) == min(n + 1, 4)
            assert (trail[-1].pose.position.x, trail[-1].pose.position.y) == tuple(poses[k, i])
