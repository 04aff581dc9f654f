"""The hand-written CDR of the mission's messages (recording.wire) against rclpy's own
serialisation of the generated conn_maint_interfaces types, both ways, on every layout the run ids
and sequence lengths give; and the MCAP schemas the recorder writes for them.

(The fast path exists for speed: rclpy's deserialisation of an Inbox of 4 entries took about 55 us
here against 3-5 us for wire's; that is a benchmark note, not an assertion.)"""

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message

from conn_maint.recording import bag, interfaces, wire
from conn_maint_interfaces.msg import Inbox, Packet, Perception, Progress, Telemetry

RUN_IDS = ["", "x", "ab", "abc", "abcd", "abcde", "abcdef", "abcdefg", "run-0123456789ab"]


@pytest.mark.parametrize("run_id", RUN_IDS)
def test_packet_both_ways(run_id):
    data = wire.encode_packet(1_500_000_000, run_id, 15, 3, 0.25, [1, 2], [3, 4], [5, 6])
    m = deserialize_message(data, Packet)
    assert (m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id) == (1, 5e8, "map")
    assert (m.run_id, m.seq, m.robot, m.nu) == (run_id, 15, 3, 0.25)
    assert m.z.tolist() == [1, 2] and m.w.tolist() == [3, 4]
    assert (m.position.x, m.position.y, m.position.z) == (5, 6, 0)
    for expected in (run_id, "another"):  # the run's fast path, and the general one
        p = wire.decode_packet(serialize_message(m), expected)
        assert (p.t_ns, p.run_id, p.seq, p.robot, p.nu) == (1_500_000_000, run_id, 15, 3, 0.25)
        assert (p.z, p.w, p.position) == ((1, 2), (3, 4), (5, 6, 0))


@pytest.mark.parametrize("run_id", RUN_IDS)
@pytest.mark.parametrize("count", [0, 1, 3])
def test_inbox_perception_telemetry_both_ways(run_id, count):
    e = wire.inbox_entries(count)
    e["sender"], e["seq"], e["arrived"] = np.arange(count), 9, np.arange(count) % 2
    e["nu"], e["nu_sent"], e["z"][:, 1], e["position"][:, 1] = 0.5, 0.75, 2.0, 7.0
    m = deserialize_message(wire.encode_inbox(10, run_id, 2, e), Inbox)
    assert (m.run_id, m.receiver, len(m.entries)) == (run_id, 2, count)
    assert [x.arrived for x in m.entries] == [bool(q % 2) for q in range(count)]
    assert all((x.nu_sent, x.z[1], x.position.y) == (0.75, 2.0, 7.0) for x in m.entries)
    for expected in (run_id, "another"):
        got = wire.decode_inbox(serialize_message(m), expected).entries
        for field in wire.ENTRY.names:  # (rclpy leaves the padding bytes as they were)
            assert np.array_equal(got[field], e[field]), field

    obstacles = np.arange(2 * count, dtype=float).reshape(count, 2)
    m = deserialize_message(
        wire.encode_perception(10, run_id, 1, [1.5, 2.5], obstacles), Perception
    )
    assert (m.pose.position.x, m.pose.position.y, m.pose.orientation.w) == (1.5, 2.5, 1.0)
    assert [(o.x, o.y, o.z) for o in m.obstacles] == [(x, y, 0.0) for x, y in obstacles]
    for expected in (run_id, "another"):
        d = wire.decode_perception(serialize_message(m), expected)
        assert d.pose[:2] == (1.5, 2.5) and d.obstacles[:, :2].tolist() == obstacles.tolist()

    path = np.arange(2 * (count + 1), dtype=float).reshape(-1, 2)
    data = wire.encode_telemetry(10, run_id, 1, 3.3, [1, 2], [3, 4], path)
    m = deserialize_message(data, Telemetry)
    assert (m.lambda2_estimate, m.u_c.y, m.u_c_filtered.x, len(m.path)) == (3.3, 2, 3, count + 1)
    for expected in (run_id, "another"):
        d = wire.decode_telemetry(serialize_message(m), expected)
        assert d.path[:, :2].tolist() == path.tolist() and d.u_c_filtered[:2] == (3, 4)


def test_the_fast_path_is_taken_for_the_run_and_not_for_another():
    data = wire.encode_telemetry(10, "run-a", 1, 3.3, [1, 2], [3, 4], np.zeros((11, 2)))
    assert wire._unpack(wire._fixed("run-a", wire.TELEMETRY), data) is not None
    assert wire._unpack(wire._fixed("run-b", wire.TELEMETRY), data) is None
    assert wire.decode_telemetry(data, "run-b").run_id == "run-a"  # read whole, the general way


def test_progress_both_ways():
    m = deserialize_message(wire.encode_progress(10, "r", 100, 5000, 1.5, 2), Progress)
    assert (m.run_id, m.step, m.steps, m.lambda2, m.failures) == ("r", 100, 5000, 1.5, 2)
    assert wire.decode_progress(serialize_message(m)) == (10, "r", 100, 5000, 1.5, 2)


def test_short_and_foreign_bytes_are_layout_errors():
    data = wire.encode_packet(10, "r", 1, 0, 0.0, [0, 0], [0, 0], [0, 0])
    for cut in (data[:3], data[:20], data[:-4]):
        with pytest.raises(wire.BadLayout):
            wire.decode_packet(cut, "r")
    with pytest.raises(wire.BadLayout):
        wire.decode_packet(b"\x00\x00" + data[2:], "r")  # big-endian encapsulation: not ours


def test_schemas_are_the_package_definitions_with_their_dependencies():
    text = interfaces.msgdef(bag.TYPESTORE, "conn_maint_interfaces/msg/Inbox")
    assert text.startswith("# What the radio (the relay node) delivers")
    assert "MSG: conn_maint_interfaces/InboxEntry\n" in text
    assert "MSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z" in text
    assert text.count("=" * 80) == 4  # Header, Time, InboxEntry, Point
    entry = bag.TYPESTORE.types["conn_maint_interfaces/msg/InboxEntry"]
    assert [f for f in entry.__dataclass_fields__ if not f.startswith("__")][:3] == [
        "seq",
        "sender",
        "arrived",
    ]
