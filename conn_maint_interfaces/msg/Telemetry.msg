# What robot i reports at a radio tick: its estimate of the algebraic connectivity, its
# connectivity control, and the motion it makes until the next tick (the world moves it along
# that path; the monitor judges connectivity at every step of it).
# Published on <team>/robot_<i>/telemetry, once per radio tick.

# stamp: sim time of the tick; frame_id: map
std_msgs/Header header
# the mission's run id
string run_id
# the robot, index i
uint32 robot
# lambda2^i = (k3 / k2) (1 - z^2_i): robot i's estimate of lambda2 at the tick [dimensionless]
float64 lambda2_estimate
# u^c_i: the connectivity control at the tick (Sabattini et al.'s csch^2 law) [m/s] (z = 0)
geometry_msgs/Vector3 u_c
# u^c_i after the low-pass filter H(s) = b / (s + b) (equal to u_c for ideal agents) [m/s]
geometry_msgs/Vector3 u_c_filtered
# its position at the tick, then after each of the M = radio.period / dt steps to the next tick,
# in frame map [m] (one point at the mission's last step)
geometry_msgs/Point[] path
