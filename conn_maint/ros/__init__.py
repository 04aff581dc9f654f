"""The distributed system: one rclpy node per process (world, relay, monitor, N robots) and the
supervisor.

The only package that imports rclpy. Nodes are thin: message -> arrays -> ``core`` -> message.
"""
