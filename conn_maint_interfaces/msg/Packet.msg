# What robot i broadcasts over the radio at a radio tick: the state of its estimator of the
# algebraic connectivity (Yang et al.), which its neighbours' estimators and controllers read.
# The radio (the relay node) decides who hears it and may lose or corrupt nu on the way
# (the paper's failure and noise model); z, w and the position travel clean.
# Published on <team>/robot_<i>/packet, once per radio tick.

# stamp: sim time of the tick it is sent for (step k at k dt); frame_id: map
std_msgs/Header header
# the mission's run id: packets of another run are dropped
string run_id
# step k of the tick (the sequence number: lost or late packets show as gaps)
uint64 seq
# the sender, robot index i (0 .. N-1)
uint32 robot
# nu_i: robot i's component of the estimated Fiedler vector [dimensionless]
float64 nu
# z^1_i, z^2_i: its PI average-consensus estimates of Ave(nu) and Ave(nu^2) [dimensionless]
float64[2] z
# w^1_i, w^2_i: the integral states of that consensus [dimensionless]
float64[2] w
# p_i: where it is at step k, in frame map [m] (z = 0: the team moves in the plane)
geometry_msgs/Point position
