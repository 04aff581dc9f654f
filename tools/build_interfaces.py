#!/usr/bin/env python3
"""Build an interface package (rosidl: C, C++ and Python type support, Fast DDS) into a venv that
holds the ROS 2 Jazzy wheels: conn_maint_interfaces, as ``make setup`` does on a fresh machine, and
the Jazzy packages of ros_interfaces/ that ``make ros2`` needs.

    .venv/bin/python tools/build_interfaces.py --venv .venv [--source ros_interfaces/tf2_msgs]

The package installs into the venv's own prefix: its libraries into ``<venv>/lib``, which the
rclpy wheels' start-up hook (ros_wheels_bootstrapper) already puts on the library path of every
Python the venv starts, its Python module into site-packages and its definitions and ament index
entry into ``<venv>/share``. So nothing has to be set before a node starts (the built libraries
carry no RPATH). On a Jazzy install colcon builds the same package from the same sources.

Needs a C and a C++ compiler (and make); CMake, the rosidl generators and ament_cmake come from
PyPI (requirements-build.txt). A missing tool stops the build with one line naming it.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

PACKAGE = "conn_maint_interfaces"  # the default --source
REPO = Path(__file__).resolve().parent.parent
# The exported CMake targets of the message wheels name two paths of the machine that built them;
# CMake refuses a target whose include directory does not exist (../shared/ros-interfaces).
FOREIGN_PYTHON_INCLUDE = "/opt/python/cp311-cp311/include/python3.11"
FOREIGN_NUMPY_INCLUDE = "/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include"


class MissingTool(Exception):
    pass


def package_name(source: Path) -> str:
    """The <name> of the package.xml in ``source``."""
    m = re.search(r"<name>\s*([\w-]+)\s*</name>", (source / "package.xml").read_text())
    if not m:
        raise RuntimeError(f"{source / 'package.xml'} names no package")
    return m.group(1)


def require_tools(venv: Path, package: str = PACKAGE) -> dict[str, str]:
    """The compilers, make and CMake the build runs, or MissingTool naming the one absent."""
    found = {
        "C compiler": shutil.which(os.environ.get("CC", "")) or shutil.which("cc"),
        "C++ compiler": shutil.which(os.environ.get("CXX", "")) or shutil.which("c++"),
        "make": shutil.which("make"),
        "cmake": str(venv / "bin" / "cmake") if (venv / "bin" / "cmake").exists() else None,
    }
    advice = {
        "C compiler": "a C compiler (Debian/Ubuntu: apt install build-essential)",
        "C++ compiler": "a C++ compiler (Debian/Ubuntu: apt install build-essential)",
        "make": "make (Debian/Ubuntu: apt install make)",
        "cmake": f"cmake in {venv}/bin (pip install -r requirements-build.txt installs it)",
    }
    for tool, path in found.items():
        if not path:
            raise MissingTool(f"building {package} needs {advice[tool]}")
    return found


def fix_exported_paths(venv: Path) -> int:
    """Point the wheels' exported CMake targets at this interpreter's and numpy's headers; returns
    how many files were rewritten (0 once done)."""
    import numpy

    here = {
        FOREIGN_PYTHON_INCLUDE: sysconfig.get_paths()["include"],
        FOREIGN_NUMPY_INCLUDE: numpy.get_include(),
    }
    pattern = re.compile("|".join(re.escape(k) for k in here))
    rewritten = 0
    for path in (venv / "share").glob("*/cmake/*.cmake"):
        text = path.read_text()
        if pattern.search(text):
            path.write_text(pattern.sub(lambda m: here[m.group(0)], text))
            rewritten += 1
    return rewritten


def build(venv: Path, source: Path, build_dir: Path, tools: dict[str, str], package: str) -> None:
    """Configure, build and install the package into the venv's prefix (the log is in the build
    folder; its tail is shown on failure)."""
    build_dir.mkdir(parents=True, exist_ok=True)
    env = dict(
        os.environ,
        PATH=f"{venv / 'bin'}{os.pathsep}{os.environ.get('PATH', '')}",
        AMENT_PREFIX_PATH=str(venv),
        CMAKE_PREFIX_PATH=str(venv),
    )
    log = build_dir / "build.log"
    steps = [
        [
            tools["cmake"],
            str(source),
            f"-DCMAKE_INSTALL_PREFIX={venv}",
            f"-DPython3_EXECUTABLE={venv / 'bin' / 'python'}",
            "-DBUILD_TESTING=OFF",
        ],
        [tools["make"], f"-j{os.cpu_count() or 1}", "install"],
    ]
    with open(log, "w") as fh:
        for argv in steps:
            fh.write("$ " + " ".join(argv) + "\n")
            fh.flush()
            done = subprocess.run(argv, cwd=build_dir, env=env, stdout=fh, stderr=fh)
            if done.returncode:
                tail = log.read_text().splitlines()[-25:]
                raise RuntimeError(
                    f"building {package} failed ({Path(argv[0]).name} exit {done.returncode}); "
                    f"the last lines of {log}:\n" + "\n".join(tail)
                )


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--venv", type=Path, default=Path(sys.prefix), help="the venv to build into"
    )
    parser.add_argument("--source", type=Path, default=REPO / PACKAGE, help="the package's folder")
    parser.add_argument("--build-dir", type=Path, help="default: <venv>/build/<package>")
    parser.add_argument(
        "--fix-paths-only",
        action="store_true",
        help="only point the wheels' exported CMake targets at this machine's headers (for a "
        "venv colcon builds with)",
    )
    args = parser.parse_args(argv)
    venv = args.venv.resolve()
    if args.fix_paths_only:
        print(f"{PACKAGE}: {fix_exported_paths(venv)} exported CMake files pointed at {venv}")
        return 0
    source = args.source.resolve()
    package = package_name(source)
    try:
        tools = require_tools(venv, package)
    except MissingTool as exc:
        target = "make setup" if package == PACKAGE else "make ros2"
        print(f"{target}: {exc}", file=sys.stderr)
        return 2
    fix_exported_paths(venv)
    try:
        build(venv, source, args.build_dir or venv / "build" / package, tools, package)
    except RuntimeError as exc:
        print(exc, file=sys.stderr)
        return 1
    print(f"{package}: built into {venv}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
