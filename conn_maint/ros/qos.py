"""Named QoS profiles, one place for all nodes (and for what the monitor writes into the bag)."""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..recording.topics import QUEUE_DEPTH

# lockstep keeps a step or two in flight; the rest is headroom for the monitor (BACKLOG)
DEPTH = QUEUE_DEPTH
# The world waits while the monitor is more than this many steps behind: with PROGRESS_EVERY, the
# world is never more than 600 steps (<= 600 messages per topic) ahead of the record, within DEPTH,
# so no reliable writer's history drops a sample the monitor has not taken.
BACKLOG = 500
PROGRESS_EVERY = 100  # the monitor reports its step this often

# Lockstep control and telemetry: nothing may be lost.
CONTROL = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE,
    history=HistoryPolicy.KEEP_LAST,
    depth=DEPTH,
    durability=DurabilityPolicy.VOLATILE,
)
# Radio packets and inboxes are read best effort by the relay and the robots, since the relay is
# the loss model and DDS retries would hide it (a best-effort reader is never resent a sample).
RADIO = QoSProfile(
    reliability=ReliabilityPolicy.BEST_EFFORT,
    history=HistoryPolicy.KEEP_LAST,
    depth=DEPTH,
    durability=DurabilityPolicy.VOLATILE,
)
# They are written reliable, so the one reliable reader, the monitor, is resent what it missed and
# records every radio message (written best effort, 151-170 of 20 001 per topic never reached it at
# N = 5 and one message per dt). Reliable writers match best-effort readers.
RADIO_OUT = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE,
    history=HistoryPolicy.KEEP_LAST,
    depth=DEPTH,
    durability=DurabilityPolicy.VOLATILE,
)
# Handshake (ready/start): late joiners still see it.
LATCHED = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE,
    history=HistoryPolicy.KEEP_LAST,
    depth=DEPTH,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)


def is_reliable(profile: QoSProfile) -> bool:
    return profile.reliability == ReliabilityPolicy.RELIABLE


def is_transient_local(profile: QoSProfile) -> bool:
    return profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
