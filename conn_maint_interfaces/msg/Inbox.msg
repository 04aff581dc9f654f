# What the radio (the relay node) delivers to robot i at a radio tick: the packets of every
# neighbour within radio range R of it (edge weight a_ij > 0), as the channel let them through.
# Published on <team>/robot_<i>/inbox, once per radio tick.

# stamp: sim time of the tick; frame_id: map
std_msgs/Header header
# the mission's run id
string run_id
# the receiver, robot index i
uint32 receiver
# one entry per neighbour in range, by increasing sender index
InboxEntry[] entries
