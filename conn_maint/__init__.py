"""conn_maint: distributed connectivity maintenance of a robot team under failure and noise.

Layout (the folder tree is the architecture):
  core/       middleware-free mathematics (numpy only); batch-first arrays
  sim/        the vectorised batch simulator and the slow per-robot reference
  recording/  ROS 2 MCAP bags written and read without ROS
  cli/        the ``conn-maint`` command line (one module per verb)
"""

__version__ = "0.1.0"
