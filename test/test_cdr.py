"""The recorder's direct reads of CDR bytes agree with rclpy's deserialisation, for any values."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message, serialize_message

from conn_maint.recording import cdr
from conn_maint.ros import messages

floats = st.floats(allow_nan=True, allow_infinity=True, width=64)
frames = st.text(
    st.characters(blacklist_characters="\x00", blacklist_categories=("Cs",)), max_size=20
)  # ROS strings: no NUL


@settings(max_examples=60, deadline=None)
@given(
    k=st.integers(0, 10**9),
    frame=frames,
    xy=st.lists(floats, min_size=2, max_size=2),
    pts=st.lists(st.lists(floats, min_size=2, max_size=2), max_size=7),
)
def test_direct_reads_equal_deserialisation(k, frame, xy, pts):
    dt_ns = 1_000_000
    for msg, count in [
        (messages.vector(k, dt_ns, xy), 3),
        (messages.pose_stamped(k, dt_ns, xy), 7),
    ]:
        msg.header.frame_id = frame
        data = serialize_message(msg)
        assert cdr.stamp_ns(data) == k * dt_ns and cdr.frame_id(data) == frame
        back = deserialize_message(data, type(msg))
        want = messages_numbers(back)
        np.testing.assert_array_equal(cdr.stamped_doubles(data, count), want)
    arr = messages.pose_array(k, dt_ns, np.array(pts).reshape(-1, 2))
    arr.header.frame_id = frame
    data = serialize_message(arr)
    got = cdr.pose_array(data)
    assert got.shape == (len(pts), 7)
    back = deserialize_message(data, type(arr))
    np.testing.assert_array_equal(
        got[:, :2], np.array([[q.position.x, q.position.y] for q in back.poses]).reshape(-1, 2)
    )
    x = xy[0]
    np.testing.assert_array_equal(cdr.float64(serialize_message(messages.scalar(x))), x)


def messages_numbers(m):
    if hasattr(m, "vector"):
        return [m.vector.x, m.vector.y, m.vector.z]
    if hasattr(m, "twist"):
        t = m.twist
        return [t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y, t.angular.z]
    p = m.pose
    return [
        p.position.x,
        p.position.y,
        p.position.z,
        p.orientation.x,
        p.orientation.y,
        p.orientation.z,
        p.orientation.w,
    ]


def test_short_bytes_are_a_bad_layout():
    data = serialize_message(messages.vector(1, 1_000_000, [1.0, 2.0]))
    try:
        cdr.stamped_doubles(data[:-8], 3)
    except cdr.BadLayout:
        return
    raise AssertionError("no BadLayout")


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(0, 7),
    frame=frames,
    t_ns=st.integers(0, 2**40),
    seed=st.integers(0, 2**32 - 1),
)
def test_the_nodes_hand_written_cdr_is_what_rclpy_reads(n, frame, t_ns, seed):
    """The hot publishers write CDR bytes themselves (cdr.encode_*); rclpy must read back the
    message its own constructor would have built (padding bytes aside: rclpy leaves them
    unset)."""
    from geometry_msgs.msg import PoseArray, PoseStamped, Vector3Stamped

    xy = np.random.default_rng(seed).normal(size=(n, 2)) * 1e3
    k, dt_ns = t_ns, 1  # step k of a 1 ns grid: the stamp is t_ns
    cases = [
        (cdr.encode_pose_array(t_ns, frame, xy), messages.pose_array(k, dt_ns, xy), PoseArray),
        (
            cdr.encode_pose_stamped(t_ns, frame, [1.25, -3.5]),
            messages.pose_stamped(k, dt_ns, [1.25, -3.5]),
            PoseStamped,
        ),
        (
            cdr.encode_vector3_stamped(t_ns, frame, [1.25, -3.5]),
            messages.vector(k, dt_ns, [1.25, -3.5]),
            Vector3Stamped,
        ),
    ]
    for raw, built, kind in cases:
        built.header.frame_id = frame
        assert len(raw) == len(serialize_message(built))
        assert deserialize_message(raw, kind) == built
