# The monitor's progress: how far the record of the true lambda2 has come. The world holds the
# mission back while the record lags (backpressure) and takes it as the acknowledgement of the
# robot failures it declared; the supervisor shows it as its progress line.
# Published on <team>/monitor/progress at the tick of every 100 steps (not recorded).

# stamp: sim time of step; frame_id: map
std_msgs/Header header
# the mission's run id
string run_id
# the last step whose lambda2 is recorded, and no further than the oldest tick a per-tick topic
# has yet to record
uint64 step
# the mission's steps (duration / dt)
uint64 steps
# the true lambda2 at that step (NaN before the first) [dimensionless]
float64 lambda2
# the robot failures the monitor has seen
uint32 failures
