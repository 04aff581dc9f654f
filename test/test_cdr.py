"""The direct reads and writes of standard messages' CDR bytes (recording.cdr: PoseArray, Float64,
stamps) agree with rclpy's serialisation, for any values."""

import numpy as np
from geometry_msgs.msg import Point, Pose, PoseArray, Quaternion
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import Float64

from conn_maint.recording import cdr

floats = st.floats(allow_nan=True, allow_infinity=True, width=64)
frames = st.text(
    st.characters(blacklist_characters="\x00", blacklist_categories=("Cs",)), max_size=20
)  # ROS strings: no NUL


def pose_array(t_ns: int, frame: str, xy) -> PoseArray:
    m = PoseArray()
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(t_ns, 1_000_000_000)
    m.header.frame_id = frame
    m.poses = [
        Pose(position=Point(x=float(x), y=float(y), z=0.0), orientation=Quaternion(w=1.0))
        for x, y in xy
    ]
    return m


@settings(max_examples=60, deadline=None)
@given(
    t_ns=st.integers(0, 2**40),
    frame=frames,
    pts=st.lists(st.lists(floats, min_size=2, max_size=2), max_size=7),
    x=floats,
)
def test_direct_reads_equal_deserialisation(t_ns, frame, pts, x):
    data = serialize_message(pose_array(t_ns, frame, pts))
    assert cdr.stamp_ns(data) == t_ns
    got = cdr.pose_array(data)
    assert got.shape == (len(pts), 7)
    back = deserialize_message(data, PoseArray)
    want = np.array([[q.position.x, q.position.y] for q in back.poses]).reshape(-1, 2)
    np.testing.assert_array_equal(got[:, :2], want)
    np.testing.assert_array_equal(cdr.float64(serialize_message(Float64(data=x))), x)


def test_short_bytes_are_a_bad_layout():
    data = serialize_message(pose_array(1, "map", [[1.0, 2.0]]))
    try:
        cdr.pose_array(data[:-8])
    except cdr.BadLayout:
        return
    raise AssertionError("no BadLayout")


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(0, 7),
    frame=frames,
    t_ns=st.integers(0, 2**40),
    seed=st.integers(0, 2**32 - 1),
    x=floats,
)
def test_the_nodes_hand_written_cdr_is_what_rclpy_reads(n, frame, t_ns, seed, x):
    """The hot publishers write CDR bytes themselves (cdr.encode_*); rclpy must read back the
    message its own constructor would have built (padding bytes aside: rclpy leaves them
    unset)."""
    xy = np.random.default_rng(seed).normal(size=(n, 2)) * 1e3
    built = pose_array(t_ns, frame, xy)
    raw = cdr.encode_pose_array(t_ns, frame, xy)
    assert len(raw) == len(serialize_message(built))
    assert deserialize_message(raw, PoseArray) == built
    value = deserialize_message(cdr.encode_float64(x), Float64).data
    assert value == x or (np.isnan(value) and np.isnan(x))
