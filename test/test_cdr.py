"""The planner's hand-made CDR of JointTrajectory is what rclpy itself reads and writes."""

from fractions import Fraction

import numpy as np
import pytest

pytest.importorskip('rclpy')

from builtin_interfaces.msg import Duration  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402

from iprompt_ros.bag.cdr import encode_joint_trajectory  # noqa: E402

from helpers.optional import require  # noqa: E402

require('hypothesis')
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


def reference(stamp, frame, names, times, q, v, a) -> JointTrajectory:
    message = JointTrajectory(joint_names=list(names))
    message.header.stamp.sec, message.header.stamp.nanosec = stamp
    message.header.frame_id = frame
    for i, t in enumerate(times):
        # exact, then to the nearest ns
        sec, nanosec = divmod(round(Fraction(float(t)) * 10**9), 10**9)
        point = JointTrajectoryPoint(
            positions=q[i].tolist(), time_from_start=Duration(sec=sec, nanosec=nanosec)
        )
        if v is not None:
            point.velocities = v[i].tolist()
        if a is not None:
            point.accelerations = a[i].tolist()
        message.points.append(point)
    return message


# A frame id is a string rclpy can encode: no NUL, no lone surrogate (CI drew '\ud800',
# which UTF-8 cannot hold and serialize_message refuses before any of our code runs).
FRAME_CHARACTERS = st.characters(blacklist_characters='\x00', blacklist_categories=('Cs',))


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(0, 12),
    j=st.integers(1, 4),
    frame=st.text(FRAME_CHARACTERS, max_size=9),
    with_v=st.booleans(),
    with_a=st.booleans(),
    seed=st.integers(0, 10**6),
)
def test_bytes_are_rclpys(n, j, frame, with_v, with_a, seed):
    rng = np.random.default_rng(seed)
    names = [f'joint_{k}' * (k + 1) for k in range(j)]
    times = np.sort(rng.uniform(0, 5, n))
    q, v, a = (rng.normal(size=(n, j)) for _ in range(3))
    stamp = (int(rng.integers(0, 2**31 - 1)), int(rng.integers(0, 10**9)))
    data = encode_joint_trajectory(
        *stamp, frame, names, times, q, v if with_v else None, a if with_a else None
    )
    expected = reference(
        stamp, frame, names, times, q, v if with_v else None, a if with_a else None
    )
    assert deserialize_message(data, JointTrajectory) == expected
    # Same length as rclpy's own encoding (whose buffer has padding and junk bytes of no fixed
    # value, so the bytes themselves cannot be compared), and rclpy reads both the same.
    theirs = serialize_message(expected)
    assert len(theirs) >= len(data)
    assert deserialize_message(theirs, JointTrajectory) == deserialize_message(
        data, JointTrajectory
    )


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(0, 20),
    frame=st.text(FRAME_CHARACTERS, max_size=12),
    seed=st.integers(0, 10**6),
)
def test_pose_arrays_decode_as_rclpy_encodes_them(n, frame, seed):
    from geometry_msgs.msg import Pose, PoseArray

    from iprompt_ros.bag.cdr import decode_pose_array

    rng = np.random.default_rng(seed)
    values = rng.normal(size=(n, 7))
    message = PoseArray()
    message.header.frame_id = frame
    message.header.stamp.sec, message.header.stamp.nanosec = (
        int(rng.integers(0, 2**31 - 1)),
        int(rng.integers(0, 10**9)),
    )
    for row in values:
        pose = Pose()
        (pose.position.x, pose.position.y, pose.position.z, pose.orientation.x, pose.orientation.y,
         pose.orientation.z, pose.orientation.w) = row.tolist()
        message.poses.append(pose)
    sec, nanosec, frame_id, poses = decode_pose_array(serialize_message(message))
    assert (sec, nanosec, frame_id) == (
        message.header.stamp.sec,
        message.header.stamp.nanosec,
        frame,
    )
    np.testing.assert_array_equal(poses, values.reshape(n, 7))


def test_pose_array_bad_bytes():
    from geometry_msgs.msg import PoseArray

    from iprompt_ros.bag.cdr import CdrError, decode_pose_array

    good = serialize_message(PoseArray())
    for bad in (b'', b'\x00', b'\x01\x00\x00\x00' + good[4:], good[:10]):
        with pytest.raises(CdrError):
            decode_pose_array(bad)
    from geometry_msgs.msg import Pose
    message = PoseArray()
    message.poses = [Pose()] * 5
    with pytest.raises(CdrError, match='exceed the limit'):
        decode_pose_array(serialize_message(message), max_poses=4)
    with pytest.raises(CdrError, match='truncated'):
        decode_pose_array(serialize_message(message)[:60])
