"""ROS 2 MCAP recording and reading, without ROS."""
