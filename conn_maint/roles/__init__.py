"""What each node of the distributed system computes, without middleware: a robot's tick and the
radio's delivery. The ROS nodes (``conn_maint.ros``) call these from their triggers, the warm-up
calls them with the types the nodes pass, and tests call them without processes."""
