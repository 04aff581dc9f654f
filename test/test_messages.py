"""Message layouts and the checks every node applies before using a message (no ROS graph
needed)."""

import math

import numpy as np
import pytest
from rclpy.serialization import serialize_message

from conn_maint.recording import health
from conn_maint.ros import diagnostics, messages

DT_NS = 1_000_000
RUN = "run-0123456789ab"


def reason(fn, *args):
    with pytest.raises(messages.BadMessage) as exc:
        fn(*args)
    return exc.value.reason


def test_packet_round_trip_and_each_rejection():
    m = messages.packet(2, 7, DT_NS, 0.5, [1.0, 2.0], [3.0, 4.0], RUN, xy=[5.0, 6.0])
    assert m.header.frame_id == f"robot_2/{RUN}"
    sender, seq, vals = messages.parse_packet(m, 3, RUN)
    assert (sender, seq) == (2, 7) and vals.tolist() == [0.5, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    assert reason(messages.parse_packet, m, 3, "run-other") == "foreign_run"
    assert reason(messages.parse_packet, m, 2, RUN) == "unknown_robot"  # robot_2 in a team of 2
    bad = messages.packet(2, 7, DT_NS, math.nan, [1.0, 2.0], [3.0, 4.0], RUN, xy=[5.0, 6.0])
    assert reason(messages.parse_packet, bad, 3, RUN) == "non_finite"
    short = messages.packet(2, 7, DT_NS, 0.5, [1.0, 2.0], [3.0, 4.0], RUN, xy=[5.0, 6.0])
    short.position = short.position[:4]
    assert reason(messages.parse_packet, short, 3, RUN) == "malformed"


def test_inbox_round_trip_and_each_rejection():
    width = len(messages.INBOX_FIELDS)
    rows = np.arange(2 * width, dtype=float).reshape(2, width)
    m = messages.inbox(4, DT_NS, [0, 2], rows, RUN)
    senders, got = messages.parse_inbox(m, 3, RUN)
    assert senders.tolist() == [0, 2] and np.array_equal(got, rows)
    assert reason(messages.parse_inbox, m, 3, "") == "foreign_run"  # an inbox of a run without id
    twice = messages.inbox(4, DT_NS, [0, 0], rows, RUN)
    assert reason(messages.parse_inbox, twice, 3, RUN) == "malformed"
    shuffled = messages.inbox(4, DT_NS, [0, 2], rows, RUN)
    shuffled.name = list(reversed(shuffled.name))
    assert reason(messages.parse_inbox, shuffled, 3, RUN) == "malformed"
    unknown = messages.inbox(4, DT_NS, [0, 5], rows, RUN)
    assert reason(messages.parse_inbox, unknown, 3, RUN) == "unknown_robot"
    rows[1, 1] = math.inf
    assert (
        reason(messages.parse_inbox, messages.inbox(4, DT_NS, [0, 2], rows, RUN), 3, RUN)
        == "non_finite"
    )


def test_step_checks():
    assert messages.step_of(messages.step_time(12345, DT_NS), DT_NS) == 12345
    off = messages.step_time(3, DT_NS)
    off.nanosec += 1
    assert reason(messages.step_of, off, DT_NS) == "off_grid_stamp"
    assert reason(messages.check_step, 4, 5) == "stale"
    assert reason(messages.check_step, 6, 5) == "future"
    messages.check_step(5, 5)
    one = serialize_message(messages.pose_array(3, DT_NS, [[0.0, 0.0]]))
    assert messages.raw_points(one, DT_NS, 1)[0] == 3
    assert reason(messages.raw_points, one, DT_NS, 2) == "malformed"
    assert reason(messages.raw_points, one[:-8], DT_NS) == "malformed"
    nan = serialize_message(messages.pose_array(3, DT_NS, [[0.0, math.nan]]))
    assert reason(messages.raw_points, nan, DT_NS) == "non_finite"
    k, v = messages.raw_stamped_xy(
        serialize_message(messages.pose_stamped(9, DT_NS, [1.5, -2.0])), 7, DT_NS
    )
    assert k == 9 and v.tolist() == [1.5, -2.0]
    assert reason(messages.finite_xy, 0.0, math.nan) == "non_finite"


def test_health_messages_round_trip_and_are_bound_to_their_run():
    d = diagnostics.counters(
        "relay", 1000, DT_NS, {"delivered": 12, "rejected_stale": 3}, RUN, warn=True
    )
    assert health.counters_of(d, RUN) == ("relay", 1000, {"delivered": 12, "rejected_stale": 3})
    assert health.counters_of(d, None)[0] == "relay"  # as read back from a recording
    with pytest.raises(health.BadHealth):
        health.counters_of(d, "run-other")
    failed = {1: health.Failure(1, 290, "no path")}
    s = diagnostics.robot_status(289, DT_NS, 3, failed, RUN)
    assert [st.level for st in s.status] == [b"\x00", b"\x02", b"\x00"]  # OK, ERROR, OK
    assert health.failures_of(s, 3, RUN) == failed
    with pytest.raises(health.BadHealth):
        health.failures_of(s, 3, "run-other")  # another run cannot declare our robots failed
    with pytest.raises(health.BadHealth):
        health.failures_of(s, 4, RUN)
