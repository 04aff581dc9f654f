"""The core, simulator, recording and CLI never import rclpy: only the future ``ros`` package
may."""

import subprocess
import sys


def non_ros_modules():
    """Every module of the package outside conn_maint.ros (found by walking it, so new ones are
    covered)."""
    import pkgutil

    import conn_maint

    return [
        m.name
        for m in pkgutil.walk_packages(conn_maint.__path__, "conn_maint.")
        if not (m.name == "conn_maint.ros" or m.name.startswith("conn_maint.ros."))
    ]


BLOCKER = """
import importlib, sys
class Block:
    def find_spec(self, name, path=None, target=None):
        if name == "rclpy" or name.startswith("rclpy."):
            raise ImportError("rclpy is blocked outside conn_maint.ros")
sys.meta_path.insert(0, Block())
for m in sys.argv[1:]:
    importlib.import_module(m)
print("ok")
"""


def test_no_rclpy_outside_ros():
    modules = non_ros_modules()
    assert "conn_maint.studies.sweep" in modules and "conn_maint.processes.children" in modules
    out = subprocess.run([sys.executable, "-c", BLOCKER, *modules], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
