"""Middleware-free core: every equation of the system, once.

Nothing under this package imports rclpy, reads a clock or does I/O (the YAML
loader in ``config`` is the one exception: it parses text it is given or a path).
Arrays are batch-first: ``(..., n_robots, ...)``, with an optional leading run axis.
"""
