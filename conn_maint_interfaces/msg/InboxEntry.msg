# One neighbour's packet as the radio delivered it to a receiver (an element of Inbox.entries).

# the step its packet was sent for (earlier than the inbox's tick when the radio delays)
uint64 seq
# the sender, neighbour index j
uint32 sender
# false: the radio lost nu_j (the receiver's policy decides what to use instead: the paper's
# default nu* = 1, the last value, nothing, or an LQE estimate)
bool arrived
# nu'_j as received: nu_j plus the channel's noise, 0 where lost [dimensionless]
float64 nu
# nu_j as sent, before the channel (what the paper's block diagram gives the estimator) [dimensionless]
float64 nu_sent
# z^1_j, z^2_j, clean [dimensionless]
float64[2] z
# w^1_j, w^2_j, clean [dimensionless]
float64[2] w
# p_j: the neighbour's true position at the tick, in frame map [m]
geometry_msgs/Point position
