# What robot i senses at a radio tick, as the world node tells it: its own pose and the point
# obstacles within its sensing horizon (sensing radius r_s, plus ros.sense_margin when it moves
# between ticks).
# Published on <team>/robot_<i>/perception, once per radio tick.

# stamp: sim time of the tick; frame_id: map
std_msgs/Header header
# the mission's run id
string run_id
# the robot, index i
uint32 robot
# p_i: its true pose at the tick, in frame map [m] (planar: z = 0, identity orientation)
geometry_msgs/Pose pose
# the point obstacles it senses, in frame map [m] (z = 0)
geometry_msgs/Point[] obstacles
