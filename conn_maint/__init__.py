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

import os as _os

# The compiled kernel runs its own threads over runs (numba prange); a BLAS pool beside them
# (numpy's eigensolves in the monitor, the N = 100 fallbacks) only competes for the same cores:
# measured 1.6x slower at N = 100 on two cores. One BLAS thread unless the user chose otherwise;
# set before numpy is first imported, which every entry point does after importing this package.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    _os.environ.setdefault(_var, "1")

__version__ = "0.1.0"
