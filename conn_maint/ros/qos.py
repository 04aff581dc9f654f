"""Named QoS profiles, one place for all nodes (and for what the monitor writes into the bag)."""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..recording.topics import QUEUE_DEPTH

# lockstep keeps a step or two in flight; the rest is headroom for the monitor (BACKLOG)
DEPTH = QUEUE_DEPTH
BACKLOG = (
    500  # the world waits while the monitor is more than this many steps behind (no silent drops)
)
PROGRESS_EVERY = 100  # the monitor reports its step this often
# So the world is never more than this many steps ahead of the last /world/poses the monitor
# recorded.
MAX_LEAD = BACKLOG + PROGRESS_EVERY

# Lockstep control and telemetry: nothing may be lost.
CONTROL = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE,
    history=HistoryPolicy.KEEP_LAST,
    depth=DEPTH,
    durability=DurabilityPolicy.VOLATILE,
)
# Radio packets: best effort, since the relay is the loss model and DDS retries would hide it.
RADIO = QoSProfile(
    reliability=ReliabilityPolicy.BEST_EFFORT,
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
