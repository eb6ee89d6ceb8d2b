"""One float-seconds-to-(sec, nanosec) conversion for every stamp and time_from_start.

It rounds to the nearest ns, with the carry into sec that the five former copies got wrong
(2.9999999999 s was 2 s 0 ns).
"""

from fractions import Fraction

import numpy as np
import pytest

from iprompt_ros.control.stamps import NANOSECONDS, sec_nanosec, split_seconds, total_nanoseconds

from helpers.optional import require

require('hypothesis')
from hypothesis import given  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


def exact(seconds: float) -> int:
    """Return the float's exact value in ns, rounded to the nearest (ties: half to even)."""
    return round(Fraction(seconds) * NANOSECONDS)


@pytest.mark.parametrize(
    'seconds, expected',
    [
        (2.9999999999, (3, 0)),
        (2.9999999994, (2, 999_999_999)),
        (0.0, (0, 0)),
        (1.5, (1, 500_000_000)),
        (0.9999999996, (1, 0)),
        (-0.25, (-1, 750_000_000)),
        (-1e-10, (0, 0)),
        (1e-9, (0, 1)),
    ],
)
def test_examples(seconds, expected):
    assert sec_nanosec(seconds) == expected


@given(st.floats(-1e6, 1e6, allow_nan=False))
def test_nearest_nanosecond_with_carry(seconds):
    sec, nanosec = sec_nanosec(seconds)
    assert 0 <= nanosec < NANOSECONDS
    # Only the product frac * 1e9 is rounded before np.round: off by at most a hair beyond half a
    # ns.
    assert abs(
        Fraction(sec * NANOSECONDS + nanosec) - Fraction(seconds) * NANOSECONDS
    ) <= Fraction(1, 2) + Fraction(1, 10**6)
    assert abs(sec * NANOSECONDS + nanosec - exact(seconds)) <= 1


@given(st.lists(st.floats(0, 1e4, allow_nan=False), max_size=20))
def test_arrays_agree_with_scalars(values):
    sec, nanosec = split_seconds(np.array(values, dtype=float))
    assert [(int(s), int(n)) for s, n in zip(sec, nanosec)] == [sec_nanosec(v) for v in values]
    assert total_nanoseconds(values).tolist() == [
        s * NANOSECONDS + n for s, n in map(sec_nanosec, values)
    ]


@pytest.mark.parametrize('bad', [float('nan'), float('inf'), -float('inf')])
def test_non_finite_is_refused(bad):
    with pytest.raises(ValueError, match='finite'):
        sec_nanosec(bad)


def test_every_converter_uses_it():
    """duration(), the built and the encoded JointTrajectory and the simulation's stamps agree."""
    pytest.importorskip('rclpy')
    from rclpy.serialization import deserialize_message
    from trajectory_msgs.msg import JointTrajectory

    from iprompt_ros.bag.cdr import encode_joint_trajectory
    from iprompt_ros.nodes.harvester_sim_node import stamp
    from iprompt_ros.ros.conversions import duration

    assert (duration(2.9999999999).sec, duration(2.9999999999).nanosec) == (3, 0)
    assert (stamp(2.9999999999).sec, stamp(2.9999999999).nanosec) == (3, 0)
    times = np.array([0.0, 0.9999999999, 2.9999999999])
    data = encode_joint_trajectory(0, 0, 'base', ['a'], times, np.zeros((3, 1)))
    points = deserialize_message(data, JointTrajectory).points
    assert [(p.time_from_start.sec, p.time_from_start.nanosec) for p in points] == [
        (0, 0),
        (1, 0),
        (3, 0),
    ]
