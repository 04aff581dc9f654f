"""Process management for the supervisor, free of ROS (testable with dummy children)."""
