"""Outputs never destroy anything: a device or FIFO is written in place or refused, never renamed
over; two outputs of one command that are one file are refused before any work; a link is
followed. Devices are made with mknod in a temporary directory, never the real /dev."""

import json
import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest
from missions import alive, read_until, start_mission

from conn_maint import files

pytestmark = pytest.mark.timeout(600)
SIM = [sys.executable, "-m", "conn_maint.cli.main", "sim", "--duration", "0.05"]


def _device(tmp_path, name, minor):
    """A character device like /dev/null (minor 3) or /dev/full (minor 7), in tmp_path."""
    path = tmp_path / name
    try:
        os.mknod(path, stat.S_IFCHR | 0o666, os.makedev(1, minor))
    except PermissionError:
        pytest.skip("mknod needs root")
    return path


def _is_device(path):
    return stat.S_ISCHR(os.lstat(path).st_mode)


def test_a_summary_to_a_null_device_is_written_in_place(tmp_path, reliability):
    null = _device(tmp_path, "null", 3)
    r = subprocess.run(SIM + ["--summary-out", str(null)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert _is_device(null)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["null"]  # no temporary left beside it
    reliability(
        "--summary-out a character device (a null device made by mknod)",
        "written in place, never renamed over",
        "exit 0; the device node is still a character device; no file left beside it",
    )


def test_a_summary_to_a_full_device_fails_and_leaves_the_device(tmp_path, reliability):
    full = _device(tmp_path, "full", 7)
    r = subprocess.run(SIM + ["--summary-out", str(full)], capture_output=True, text=True)
    assert r.returncode != 0 and "No space left on device" in r.stderr, r.stderr
    assert _is_device(full)
    reliability(
        "--summary-out a device that refuses writes (a full device made by mknod)",
        "an error naming the cause; the device stays a device",
        f"exit {r.returncode}: `{r.stderr.strip().splitlines()[-1]}`; still a character device",
    )


@pytest.mark.parametrize("verb", ["sim", "run"])
def test_a_recording_to_a_device_or_fifo_is_refused_up_front(tmp_path, verb, reliability):
    null = _device(tmp_path, "null", 3)
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    for target in (null, fifo):
        r = subprocess.run(
            [sys.executable, "-m", "conn_maint.cli.main", verb, "--out", str(target)],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert r.returncode == 2 and "not a regular file" in r.stderr, r.stderr
        assert "started" not in r.stderr
    assert _is_device(null) and stat.S_ISFIFO(os.lstat(fifo).st_mode)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fifo", "null"]
    reliability(
        f"{verb} --out a character device or a FIFO",
        "refused before any work (a recording grows under <name>.partial and is renamed)",
        "exit 2, 'not a regular file'; both nodes untouched, nothing written beside them",
    )


@pytest.mark.parametrize("verb", ["sim", "run"])
def test_two_outputs_that_are_one_file_are_refused_up_front(tmp_path, verb, reliability):
    rec = tmp_path / "r.mcap"
    link = tmp_path / "link.json"
    link.symlink_to(rec)
    for summary_out in (rec, link, tmp_path / "r.mcap.partial"):
        r = subprocess.run(
            [sys.executable, "-m", "conn_maint.cli.main", verb, "--out", str(rec)]
            + ["--summary-out", str(summary_out)],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert r.returncode == 2 and "are the same file" in r.stderr, r.stderr
    assert not rec.exists()
    reliability(
        f"{verb} --summary-out the same file as --out (directly, by a link, or its .partial)",
        "refused before any work",
        "exit 2, '... are the same file: one would overwrite the other'",
    )


def test_a_summary_through_a_link_replaces_its_target_and_keeps_the_link(tmp_path):
    target = tmp_path / "real.json"
    target.write_text("old\n")
    link = tmp_path / "s.json"
    link.symlink_to(target)
    r = subprocess.run(SIM + ["--summary-out", str(link)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert link.is_symlink() and json.loads(target.read_text())["runs"]


def test_a_results_table_to_a_device_is_refused(tmp_path):
    null = _device(tmp_path, "null", 3)
    r = subprocess.run(
        [sys.executable, "-m", "conn_maint.cli.main", "sweep", "--grid", "channel.p_fail=0,0.1"]
        + ["--seeds", "1", "--duration", "0.05", "--out", str(null)],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2 and "not a regular file" in r.stderr, r.stderr
    assert _is_device(null)


def test_files_write_in_place_to_streams_and_refuse_what_they_cannot_write(tmp_path):
    null = _device(tmp_path, "null", 3)
    files.write_text(null, "x\n")
    assert _is_device(null)
    with pytest.raises(files.OutputFileError, match="is a directory"):
        files.write_text(tmp_path, "x\n")
    with pytest.raises(files.OutputFileError, match="not a regular file"):
        files.require_file(null, "a recording")


def test_localhost_only_keeps_discovery_beyond_the_host_from_the_nodes(tmp_path, reliability):
    beyond = {"ROS_STATIC_PEERS": "192.0.2.1", "FASTDDS_DEFAULT_PROFILES_FILE": "/nonexistent"}
    os.environ.update(beyond)
    try:
        proc, _ = start_mission(tmp_path, robots="2", duration="2")
    finally:
        for k in beyond:
            del os.environ[k]
    lines, pids = read_until(proc, "nodes ready")
    try:
        envs = {}
        for name, pid in pids.items():
            with open(f"/proc/{pid}/environ", "rb") as fh:
                envs[name] = dict(kv.split(b"=", 1) for kv in fh.read().split(b"\0") if b"=" in kv)
    finally:
        proc.terminate()
        proc.communicate(timeout=120)
    assert not any(alive(p) for p in pids.values())
    said = next(line for line in lines if "not passing" in line)
    assert all(k in said for k in beyond), said
    for name, env in envs.items():
        # the mission's own Fast DDS profile instead (ros/dds.py), which is loopback only
        assert env[b"ROS_AUTOMATIC_DISCOVERY_RANGE"] == b"SYSTEM_DEFAULT", name
        assert not {k.encode() for k in beyond} & set(env), name
        assert env[b"FASTRTPS_DEFAULT_PROFILES_FILE"].endswith(b"/fastdds.xml"), name
    reliability(
        "ROS_STATIC_PEERS and a Fast DDS profile set when a mission starts (localhost only)",
        "the nodes never get them; the supervisor says so",
        f"none of {len(envs)} nodes' environments holds them; 'not passing ...' logged",
    )


def test_the_mission_profile_is_udp_only_and_loopback_only_on_localhost():
    import xml.etree.ElementTree as ET

    from conn_maint.ros import dds

    ns = {"f": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}
    for robots, period, localhost in ((5, 1, True), (50, 10, False)):
        root = ET.fromstring(dds.profile_xml(robots, period, localhost))
        types = [t.text for t in root.findall(".//f:transport_descriptor/f:type", ns)]
        assert types == ["UDPv4"]  # no shared memory: see ros/dds.py
        assert root.find(".//f:useBuiltinTransports", ns).text == "false"
        peers = int(root.find(".//f:maxInitialPeersRange", ns).text)
        assert peers >= robots + 4  # every participant of the mission is announced to
        white = root.findall(".//f:interfaceWhiteList/f:address", ns)
        assert [a.text for a in white] == (["127.0.0.1"] if localhost else [])
        where = [a.text for a in root.findall(".//f:rtps//f:udpv4/f:address", ns)]
        assert where == (["127.0.0.1"] * 3 if localhost else [])
    assert dds.profile_env("p.xml", True)["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SYSTEM_DEFAULT"
    assert "ROS_AUTOMATIC_DISCOVERY_RANGE" not in dds.profile_env("p.xml", False)


def test_a_tool_gets_the_missions_transport_in_the_users_range(tmp_path, monkeypatch):
    from conn_maint.ros import dds

    monkeypatch.delenv(dds.PROFILE_ENV, raising=False)
    monkeypatch.delenv("ROS_AUTOMATIC_DISCOVERY_RANGE", raising=False)
    env = dds.tool_profile_env(str(tmp_path))  # the default range, SUBNET: UDP, no whitelist
    assert "ROS_AUTOMATIC_DISCOVERY_RANGE" not in env
    assert "interfaceWhiteList" not in Path(env[dds.PROFILE_ENV]).read_text()
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env = dds.tool_profile_env(str(tmp_path))
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SYSTEM_DEFAULT"
    assert "127.0.0.1" in Path(env[dds.PROFILE_ENV]).read_text()
    for range_ in ("OFF", "SYSTEM_DEFAULT"):  # the user's own choice of transport: left alone
        monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", range_)
        assert dds.tool_profile_env(str(tmp_path)) == {}
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.setenv(dds.PROFILE_ENV, "/somewhere/mine.xml")
    assert dds.tool_profile_env(str(tmp_path)) == {}
