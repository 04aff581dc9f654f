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
# Radio packets and inboxes as the relay and the robots read them (``radio_in``). In async, best
# effort: the relay is the loss model, and a deployed radio is not resent what it missed. In
# lockstep and realtime, reliable: the relay is still the only loss model (its flags say what was
# lost), and a sample DDS dropped would be a difference from the batch simulator; a reliable reader
# is resent what it missed, so no wall-clock deadline has to stand in for a missing message.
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


def radio_in(mode: str) -> QoSProfile:
    """The QoS the relay and the robots read radio topics with in ``ros.mode`` ``mode``."""
    return RADIO if mode == "async" else RADIO_OUT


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
