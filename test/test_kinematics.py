"""SCARA PRR kinematics: FK / IK round trips, Jacobian, limits, reach, time scaling."""

import numpy as np
import pytest

from iprompt_ros.config.params import PlannerParams
from iprompt_ros.errors import WorkspaceError
from iprompt_ros.planning.kinematics import ScaraKinematics
from iprompt_ros.planning.time_scaling import time_scale

from helpers.optional import require

require('hypothesis')
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

PARAMS = PlannerParams.default()
KIN = ScaraKinematics(PARAMS.arm)
LOW, HIGH = np.array(PARAMS.arm.position_min), np.array(PARAMS.arm.position_max)

# Away from the stretched (theta_2 = 0) and folded (theta_2 = pi) singularities, where IK is
# ill-posed.
joint_vectors = st.tuples(st.floats(LOW[0], HIGH[0]), st.floats(LOW[1], HIGH[1]),
                          st.floats(LOW[2] + 0.05, HIGH[2] - 0.05)).map(np.array)


@given(q=joint_vectors)
def test_ik_after_fk_is_identity(q):
    np.testing.assert_allclose(KIN.inverse(KIN.forward(q))[0], q, atol=1e-9)


@settings(max_examples=50)
@given(q=st.lists(joint_vectors, min_size=1, max_size=20))
def test_batched_round_trip_and_limits(q):
    q = np.array(q)
    back = KIN.inverse(KIN.forward(q))
    np.testing.assert_allclose(back, q, atol=1e-9)
    assert KIN.within_limits(back).all()
    np.testing.assert_allclose(KIN.forward(back), KIN.forward(q), atol=1e-12)


def test_forward_matches_link_lengths():
    l1, l2 = PARAMS.arm.link1_length, PARAMS.arm.link2_length + PARAMS.arm.gripper_length
    np.testing.assert_allclose(
        KIN.forward(np.array([0.1, 0.0, 0.0]))[0], [l1 + l2, 0.0, 0.1], atol=1e-12
    )
    np.testing.assert_allclose(
        KIN.forward(np.array([0.0, np.pi / 2, np.pi / 2]))[0], [-l2, l1, 0.0], atol=1e-12
    )


@given(q=joint_vectors)
def test_jacobian_matches_finite_differences(q):
    eps = 1e-6
    numeric = np.stack([(KIN.forward(q + eps * e)[0] - KIN.forward(q - eps * e)[0]) / (2 * eps)
                        for e in np.eye(3)], axis=1)
    np.testing.assert_allclose(KIN.jacobian(q)[0], numeric, atol=1e-8)


def test_elbow_branch_is_kept():
    point = KIN.forward(np.array([0.2, 0.8, 1.2]))
    assert KIN.inverse(point, elbow=1)[0, 2] > 0
    assert KIN.inverse(point, elbow=-1)[0, 2] < 0
    np.testing.assert_allclose(KIN.forward(KIN.inverse(point, elbow=-1)), point, atol=1e-12)


@pytest.mark.parametrize('point', [[1.0, 0.0, 0.2], [0.0, 0.0, 0.2], [0.0, 0.5, 0.2]])
def test_unreachable_points_rejected(point):
    with pytest.raises(WorkspaceError, match='outside the arm'):
        KIN.check_reachable(np.array([point]), ['target'])


def test_points_needing_joints_outside_limits_rejected():
    behind = KIN.forward(np.array([0.2, -0.5, 1.0]))     # shoulder below its lower limit 0
    with pytest.raises(WorkspaceError, match='outside the limits'):
        KIN.check_reachable(behind, ['target'])
    with pytest.raises(WorkspaceError, match='outside the limits'):
        KIN.check_reachable(np.array([[0.0, 0.25, 0.7]]), ['target'])   # above the z travel
    assert not KIN.reachable(np.array([[0.0, 0.25, 0.7]]))[0]
    assert KIN.reachable(np.array([[0.0, 0.25, 0.3]]))[0]


def test_clip_reports_rows():
    q = np.array([[0.1, 0.5, 0.5], [0.6, 0.5, 0.5], [0.1, -0.1, 3.5]])
    clipped, changed = KIN.clip(q)
    assert changed.tolist() == [False, True, True]
    assert KIN.within_limits(clipped).all()
    np.testing.assert_array_equal(clipped[0], q[0])


class TestTimeScale:
    def test_limits_hold_after_scaling(self):
        t = np.linspace(0.0, 1.0, 200)
        q = np.stack([0.3 * t, 2.0 * np.sin(3 * t), 1.0 + np.sin(6 * t)], axis=1)
        timed = time_scale(t, q, KIN.velocity_max, KIN.acceleration_max)
        assert timed.scales[0] > 1.0
        assert np.all(np.abs(timed.velocities) <= KIN.velocity_max * (1 + 1e-9))
        assert np.all(np.abs(timed.accelerations) <= KIN.acceleration_max * (1 + 1e-9))
        assert timed.times[-1] == pytest.approx(timed.scales[0])
        # the velocities are those of the scaled timing
        np.testing.assert_allclose(
            timed.velocities[1:-1],
            (q[2:] - q[:-2]) / (timed.times[2:] - timed.times[:-2])[:, None],
        )

    def test_slow_path_untouched(self):
        t = np.linspace(0.0, 10.0, 50)
        q = np.stack([0.01 * t, 0.01 * t, 0.01 * t], axis=1)
        timed = time_scale(t, q, KIN.velocity_max, KIN.acceleration_max)
        assert timed.scales == (1.0,)
        np.testing.assert_array_equal(timed.times, t)

    def test_segments_scale_separately(self):
        t = np.linspace(0.0, 1.0, 101)
        q = np.zeros((101, 3))
        q[:50, 1] = 0.1 * t[:50]                     # gentle
        q[50:, 1] = 0.05 + 20.0 * (t[50:] - 0.5)  # brisk
        timed = time_scale(
            t, q, KIN.velocity_max, KIN.acceleration_max, [slice(0, 50), slice(50, 101)]
        )
        assert timed.scales[0] == 1.0 and timed.scales[1] > 5.0
        assert np.all(np.diff(timed.times) > 0)
        assert np.all(np.abs(timed.velocities) <= KIN.velocity_max * (1 + 1e-9))
