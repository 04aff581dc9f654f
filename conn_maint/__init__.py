"""conn_maint: distributed connectivity maintenance of a robot team under failure and noise.

Layout (the folder tree is the architecture; README.md describes each module):
  core/       middleware-free mathematics: numba-compiled row functions, the one implementation
  sim/        the compiled batch kernel and the plain-Python per-robot reference (the oracle)
  recording/  ROS 2 MCAP bags written and read without ROS
  studies/    sweeps, the trusted results file, presets, the reproduction and the calibration
  ros/        the distributed system (the only package that imports rclpy)
  processes/  child processes: process groups, graded shutdown, parent-death signals,
              domain leases
  cli/        the ``conn-maint`` command line (one module per verb)
"""

__version__ = "0.1.0"
