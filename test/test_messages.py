"""The checks every node applies before using a message (no ROS graph needed): each reason a
message is dropped, on the mission's own types (conn_maint_interfaces) as the nodes take them."""

import math

import numpy as np
import pytest
from geometry_msgs.msg import Point, Pose, PoseArray
from rclpy.serialization import serialize_message

from conn_maint.recording import health, wire
from conn_maint.ros import diagnostics, messages

DT_NS = 1_000_000
RUN = "run-0123456789ab"


def reason(fn, *args):
    with pytest.raises(messages.BadMessage) as exc:
        fn(*args)
    return exc.value.reason


def packet(robot=2, seq=7, nu=0.5, run=RUN, t_ns=None):
    t_ns = seq * DT_NS if t_ns is None else t_ns
    return wire.encode_packet(t_ns, run, seq, robot, nu, [1.0, 2.0], [3.0, 4.0], [5.0, 6.0])


def test_packet_and_each_rejection():
    p = messages.parse_packet(packet(), 3, RUN, 2, DT_NS)
    assert (p.robot, p.seq, p.nu, p.z, p.w, p.position) == (
        2,
        7,
        0.5,
        (1.0, 2.0),
        (3.0, 4.0),
        (5.0, 6.0, 0.0),
    )
    assert reason(messages.parse_packet, packet(), 3, "run-other", 2, DT_NS) == "foreign_run"
    assert reason(messages.parse_packet, packet(), 2, RUN, 2, DT_NS) == "unknown_robot"
    assert reason(messages.parse_packet, packet(), 3, RUN, 1, DT_NS) == "unknown_robot"
    assert reason(messages.parse_packet, packet(nu=math.nan), 3, RUN, 2, DT_NS) == "non_finite"
    assert reason(messages.parse_packet, packet()[:-8], 3, RUN, 2, DT_NS) == "malformed"
    off_seq = packet(t_ns=8 * DT_NS)  # stamped at step 8, seq 7
    assert reason(messages.parse_packet, off_seq, 3, RUN, 2, DT_NS) == "malformed"
    off_grid = packet(t_ns=7 * DT_NS + 1)
    assert reason(messages.parse_packet, off_grid, 3, RUN, 2, DT_NS) == "off_grid_stamp"


def inbox(senders, run=RUN, receiver=1, k=4, seq=None):
    e = wire.inbox_entries(len(senders))
    e["sender"] = senders
    e["seq"] = k if seq is None else seq
    e["arrived"] = 1
    e["nu"] = np.arange(len(senders)) + 0.5
    return wire.encode_inbox(k * DT_NS, run, receiver, e), e


def test_inbox_and_each_rejection():
    data, e = inbox([0, 2])
    k, got = messages.parse_inbox(data, 3, RUN, 1, DT_NS)
    assert k == 4 and got["sender"].tolist() == [0, 2] and got["nu"].tolist() == [0.5, 1.5]
    assert reason(messages.parse_inbox, data, 3, "", 1, DT_NS) == "foreign_run"
    assert reason(messages.parse_inbox, data, 3, RUN, 0, DT_NS) == "malformed"  # not its inbox
    assert reason(messages.parse_inbox, inbox([0, 0])[0], 3, RUN, 1, DT_NS) == "malformed"
    assert reason(messages.parse_inbox, inbox([0, 1])[0], 3, RUN, 1, DT_NS) == "malformed"
    assert reason(messages.parse_inbox, inbox([0, 5])[0], 3, RUN, 1, DT_NS) == "unknown_robot"
    late = inbox([0, 2], seq=5)[0]  # a packet sent after the inbox's tick
    assert reason(messages.parse_inbox, late, 3, RUN, 1, DT_NS) == "malformed"
    e["z"][1, 0] = math.inf
    bad = wire.encode_inbox(4 * DT_NS, RUN, 1, e)
    assert reason(messages.parse_inbox, bad, 3, RUN, 1, DT_NS) == "non_finite"
    assert reason(messages.parse_inbox, data[:-5], 3, RUN, 1, DT_NS) == "malformed"
    assert messages.parse_inbox(inbox([])[0], 3, RUN, 1, DT_NS)[1].shape == (0,)


def test_perception_and_telemetry_and_their_rejections():
    data = wire.encode_perception(3 * DT_NS, RUN, 1, [1.5, -2.0], [[0.0, 1.0], [2.0, 3.0]])
    k, xy, obstacles = messages.parse_perception(data, 3, RUN, 1, DT_NS)
    assert k == 3 and xy.tolist() == [1.5, -2.0] and obstacles.tolist() == [[0, 1], [2, 3]]
    assert reason(messages.parse_perception, data, 3, RUN, 2, DT_NS) == "unknown_robot"
    nan = wire.encode_perception(3 * DT_NS, RUN, 1, [1.5, -2.0], [[0.0, math.nan]])
    assert reason(messages.parse_perception, nan, 3, RUN, 1, DT_NS) == "non_finite"
    path = [[0.0, 0.0], [0.1, 0.0], [0.2, 0.0]]
    data = wire.encode_telemetry(3 * DT_NS, RUN, 0, 2.5, [1.0, 2.0], [0.5, 1.0], path)
    k, m = messages.parse_telemetry(data, 3, RUN, 0, DT_NS)
    assert k == 3 and m.lambda2_estimate == 2.5 and m.path[:, :2].tolist() == path
    assert reason(messages.parse_telemetry, data, 3, "run-x", 0, DT_NS) == "foreign_run"
    empty = wire.encode_telemetry(3 * DT_NS, RUN, 0, 2.5, [1.0, 2.0], [0.5, 1.0], [])
    assert reason(messages.parse_telemetry, empty, 3, RUN, 0, DT_NS) == "malformed"
    inf = wire.encode_telemetry(3 * DT_NS, RUN, 0, math.inf, [1.0, 2.0], [0.5, 1.0], path)
    assert reason(messages.parse_telemetry, inf, 3, RUN, 0, DT_NS) == "non_finite"


def test_progress_of_this_run_only():
    data = wire.encode_progress(100 * DT_NS, RUN, 100, 5000, 1.25, 1)
    assert messages.parse_progress(data, RUN).step == 100
    assert messages.parse_progress(data, "run-other") is None
    assert messages.parse_progress(data[:-6], RUN) is None


def test_step_checks_and_pose_arrays():
    assert messages.step_of_ns(12345 * DT_NS, DT_NS) == 12345
    assert reason(messages.step_of_ns, 3 * DT_NS + 1, DT_NS) == "off_grid_stamp"
    assert reason(messages.check_step, 4, 5) == "stale"
    assert reason(messages.check_step, 6, 5) == "future"
    messages.check_step(5, 5)
    msg = PoseArray(poses=[Pose(position=Point(x=0.0, y=0.0))])
    msg.header.stamp = messages.step_time(3, DT_NS)
    one = serialize_message(msg)
    assert messages.raw_points(one, DT_NS, 1)[0] == 3
    assert reason(messages.raw_points, one, DT_NS, 2) == "malformed"
    assert reason(messages.raw_points, one[:-8], DT_NS) == "malformed"
    msg.poses[0].position.y = math.nan
    assert reason(messages.raw_points, serialize_message(msg), DT_NS) == "non_finite"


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
