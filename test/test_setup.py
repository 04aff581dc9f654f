"""``make setup``'s build of the mission's messages: a tool it needs and cannot find stops it with
one line saying what to install, before anything is built; the package it built is the one the
nodes load."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
BUILD = REPO / "tools" / "build_interfaces.py"


def _build(tmp_path, env_path: str, venv: Path):
    env = {k: v for k, v in os.environ.items() if k not in ("CC", "CXX")}
    env["PATH"] = env_path
    return subprocess.run(
        [sys.executable, str(BUILD), "--venv", str(venv), "--build-dir", str(tmp_path / "b")],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )


def test_no_compiler_stops_the_build_with_one_line(tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    out = _build(tmp_path, str(empty), Path(sys.prefix))
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert lines == [
        "make setup: building conn_maint_interfaces needs a C compiler (Debian/Ubuntu: apt "
        "install build-essential)"
    ]
    assert not (tmp_path / "b").exists()  # nothing was started


def test_no_cmake_in_the_venv_is_named(tmp_path):
    venv = tmp_path / "venv"
    (venv / "bin").mkdir(parents=True)  # a venv without requirements-build.txt's cmake
    out = _build(tmp_path, os.environ["PATH"], venv)
    assert out.returncode == 2 and "needs cmake in" in out.stderr, out.stderr
    assert "requirements-build.txt" in out.stderr


@pytest.mark.parametrize("name", ["Packet", "Inbox", "Perception", "Telemetry", "Progress"])
def test_the_built_messages_are_the_sources_definitions(name):
    """What make setup installed into the venv is built from this checkout's .msg files (a
    stale build would load other fields than the recorder writes)."""
    import importlib

    installed = Path(sys.prefix) / "share" / "conn_maint_interfaces" / "msg" / f"{name}.msg"
    source = REPO / "conn_maint_interfaces" / "msg" / f"{name}.msg"
    assert installed.read_text() == source.read_text()
    cls = getattr(importlib.import_module("conn_maint_interfaces.msg"), name)
    fields = [f.lstrip("_") for f in cls.__slots__ if f != "_check_fields"]
    declared = [
        line.split()[1]
        for line in source.read_text().splitlines()
        if line.strip() and not line.startswith("#")
    ]
    assert fields == declared
