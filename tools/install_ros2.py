#!/usr/bin/env python3
"""Put the real ROS 2 Jazzy command line into the project's venv, as ``make ros2`` does:

    .venv/bin/python tools/install_ros2.py --venv .venv --wheels DIR [DIR ...]

- the pure-Python wheels of ros2cli (ros2 topic, node, param, service, interface, pkg, run) and of
  launch / launch_ros / ros2launch (``ros2 launch``) from the given folders: in this project's CI
  the wheels of ../shared/, for a user those that ``tools/build_ros_wheels.sh`` builds from the
  tagged Jazzy sources;
- the Jazzy interface packages that no registry publishes (ros_interfaces/: composition_interfaces,
  which launch_ros imports, and tf2_msgs for /tf), built by tools/build_interfaces.py;
- conn_maint itself in the venv's ament index (package.xml, launch file, config, executables in
  lib/conn_maint/), so that ``ros2 run conn_maint robot_node`` and ``ros2 launch conn_maint
  mission.launch.py`` find it;
- ``<venv>/bin/ros2``: a wrapper that names the venv as the ROS prefix (AMENT_PREFIX_PATH) and
  runs ros2cli with the venv's Python, whose start-up hook sets the library path. A plain shell
  then needs nothing else: ``.venv/bin/ros2 topic list``.
"""

from __future__ import annotations

import argparse
import re
import stat
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
# the wheels a working `ros2` and `ros2 launch` need, by distribution name prefix
NEEDED = ("ros2cli-", "ros2topic-", "ros2node-", "ros2param-", "ros2interface-", "ros2pkg-")
NEEDED += ("ros2run-", "ros2service-", "rosidl_runtime_py-", "launch-", "launch_ros-")
NEEDED += ("ros2launch-", "launch_xml-", "launch_yaml-")
INTERFACES = ("composition_interfaces", "tf2_msgs")
WRAPPER = """#!/bin/sh
# The real ros2cli with this venv as its ROS prefix (written by conn_maint's `make ros2`; a pip
# reinstall of ros2cli overwrites it, `make ros2` writes it again).
prefix="$(cd "$(dirname "$0")/.." && pwd)"
export AMENT_PREFIX_PATH="$prefix${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
exec "$prefix/bin/python" -c \\
    'import sys; from ros2cli.cli import main; sys.argv[0] = "ros2"; sys.exit(main())' "$@"
"""


class Missing(Exception):
    pass


def find_wheels(folders: list[Path]) -> list[Path]:
    """Every wheel of ``folders``; Missing names the needed ones that are absent."""
    wheels = sorted(w for f in folders for w in f.glob("*.whl"))
    names = [w.name for w in wheels]
    absent = [n.rstrip("-") for n in NEEDED if not any(x.startswith(n) for x in names)]
    if absent:
        where = " ".join(str(f) for f in folders) or "(no folder)"
        raise Missing(
            f"no wheel of {', '.join(absent)} in {where}: build them with "
            "`tools/build_ros_wheels.sh wheels/ros` (needs git and github.com), then "
            "`make ros2 ROS_WHEELS=wheels/ros`"
        )
    return wheels


def pip_install(venv: Path, wheels: list[Path]) -> None:
    pip = [str(venv / "bin" / "python"), "-m", "pip", "install", "--quiet"]
    subprocess.run(pip + ["-r", str(REPO / "requirements-ros2.txt")], check=True)
    subprocess.run(pip + ["--no-deps", "--force-reinstall", *map(str, wheels)], check=True)


def build_interfaces(venv: Path) -> None:
    """The interface packages of ros_interfaces/, each unless it is already in the venv's index."""
    index = venv / "share" / "ament_index" / "resource_index" / "packages"
    for name in INTERFACES:
        if (index / name).exists():
            continue
        argv = [str(venv / "bin" / "python"), str(REPO / "tools" / "build_interfaces.py")]
        argv += ["--venv", str(venv), "--source", str(REPO / "ros_interfaces" / name)]
        subprocess.run(argv, check=True)


def console_scripts() -> list[str]:
    """The executables setup.py declares (``name = conn_maint...``)."""
    return re.findall(r'"([\w-]+) = conn_maint', (REPO / "setup.py").read_text())


def link(target: Path, at: Path) -> None:
    at.parent.mkdir(parents=True, exist_ok=True)
    if at.is_symlink() or at.exists():
        at.unlink()
    at.symlink_to(target)


def register_package(venv: Path) -> None:
    """conn_maint in the venv's ament index, laid out as a colcon install lays it out."""
    share = venv / "share"
    marker = share / "ament_index" / "resource_index" / "packages" / "conn_maint"
    marker.parent.mkdir(parents=True, exist_ok=True)
    marker.write_text("")
    link(REPO / "package.xml", share / "conn_maint" / "package.xml")
    # each file linked (ros2 launch walks the share folder without following linked folders)
    for folder, pattern in (
        ("launch_scripts", "*.launch.py"),
        ("config", "*.yaml"),
        ("foxglove", "*.json"),
    ):
        into = share / "conn_maint" / ("launch" if folder == "launch_scripts" else folder)
        if into.is_symlink():
            into.unlink()
        for f in sorted((REPO / folder).glob(pattern)):
            link(f, into / f.name)
    for exe in console_scripts():
        link(venv / "bin" / exe, venv / "lib" / "conn_maint" / exe)


def write_wrapper(venv: Path) -> Path:
    ros2 = venv / "bin" / "ros2"
    ros2.unlink(missing_ok=True)
    ros2.write_text(WRAPPER)
    ros2.chmod(ros2.stat().st_mode | stat.S_IXUSR | stat.S_IXGRP | stat.S_IXOTH)
    return ros2


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--venv", type=Path, default=Path(sys.prefix), help="the venv")
    parser.add_argument(
        "--wheels", type=Path, nargs="+", required=True, help="folders holding the wheels"
    )
    args = parser.parse_args(argv)
    venv = args.venv.resolve()
    try:
        wheels = find_wheels(args.wheels)
    except Missing as exc:
        print(f"make ros2: {exc}", file=sys.stderr)
        return 2
    pip_install(venv, wheels)
    build_interfaces(venv)
    register_package(venv)
    print(f"make ros2: {write_wrapper(venv)} (ros2cli, ros2 launch, tf2_msgs, conn_maint indexed)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
