"""The core, simulator, recording and CLI never import rclpy: only the future ``ros`` package may."""

import subprocess
import sys

MODULES = ["conn_maint.core.config", "conn_maint.core.graph", "conn_maint.core.channel", "conn_maint.core.estimator",
           "conn_maint.core.control", "conn_maint.core.controller", "conn_maint.core.scenario",
           "conn_maint.core.metrics", "conn_maint.sim.batch", "conn_maint.sim.reference",
           "conn_maint.recording.bag", "conn_maint.recording.topics", "conn_maint.recording.sim_record",
           "conn_maint.cli.main", "conn_maint.cli.sim", "conn_maint.cli.bench"]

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
    out = subprocess.run([sys.executable, "-c", BLOCKER, *MODULES], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
