"""The style gate, as ament packages have one (ament_flake8): ruff lint and format at line length
99 (ruff.toml), so `colcon test` and `make test` users see what CI sees."""

import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def ruff(*args):
    exe = shutil.which("ruff", path=str(Path(sys.executable).parent)) or shutil.which("ruff")
    assert exe, "ruff is pinned in requirements.txt; `make setup` installs it"
    return subprocess.run([exe, *args], cwd=ROOT, capture_output=True, text=True)


def test_ruff_lint_is_clean():
    r = ruff("check", ".")
    assert r.returncode == 0, r.stdout[-3000:]


def test_ruff_format_is_applied():
    r = ruff("format", "--check", ".")
    assert r.returncode == 0, r.stdout[-3000:]


def test_package_xml_declares_every_ros_package_the_code_imports():
    """A colcon/rosdep user installs what package.xml names: every ROS package imported under
    conn_maint/ (a top-level module that is in the ament index) must be an exec_depend."""
    import ast
    import re

    index = Path(sys.prefix) / "share" / "ament_index" / "resource_index" / "packages"
    ros_packages = {p.name for p in index.iterdir()}
    imported = set()
    for path in (ROOT / "conn_maint").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                imported |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
                imported.add(node.module.split(".")[0])
    declared = set(
        re.findall(r"<exec_depend>([\w-]+)</exec_depend>", (ROOT / "package.xml").read_text())
    )
    assert "rclpy" in imported and "conn_maint_interfaces" in imported
    assert sorted((imported & ros_packages) - declared) == []
    # and the Python libraries rosdep knows under python3-<name> (-pip where only PyPI has them)
    for lib in ("numpy", "numba", "yaml", "scipy", "mcap", "rosbags", "optuna", "matplotlib"):
        assert lib in imported, lib
        assert any(d.startswith(f"python3-{lib}") for d in declared), lib


def test_every_flag_of_every_verb_says_what_it_does():
    """`conn-maint VERB --help` documents each option (a flag without help text is a bug)."""
    import argparse

    from conn_maint.cli import main

    parser = main.build_parser()
    verbs = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name, sub in verbs.choices.items():
        for action in sub._actions:
            if action.option_strings and action.help in (None, ""):
                raise AssertionError(f"conn-maint {name} {action.option_strings[0]}: no help")
