"""JointState fields to the arm's joints (iprompt_ros.ros.conversions)."""

import numpy as np
import pytest

from iprompt_ros.ros.conversions import (JointStateError, arm_joint_positions,
                                         arm_joint_velocities)

ARM = ('scara_z_joint', 'scara_shoulder_joint', 'scara_elbow_joint')
NAMES = ['wheel', 'scara_elbow_joint', 'scara_z_joint', 'scara_shoulder_joint']


def test_the_arms_positions_and_velocities_in_its_own_order():
    positions = arm_joint_positions(NAMES, [9.0, 3.0, 1.0, 2.0], [], [], ARM)
    np.testing.assert_array_equal(positions, [1.0, 2.0, 3.0])
    velocities = arm_joint_velocities(NAMES, [9.0, -0.3, 0.1, 0.2], ARM)
    np.testing.assert_array_equal(velocities, [0.1, 0.2, -0.3])


def test_a_state_without_usable_velocities_gives_none():
    assert arm_joint_velocities(NAMES, [], ARM) is None             # legal: positions only
    assert arm_joint_velocities(NAMES, [0.0, np.nan, 0.0, 0.0], ARM) is None


def test_a_state_of_mismatched_arrays_is_refused():
    with pytest.raises(JointStateError, match='velocity'):
        arm_joint_positions(NAMES, [0.0] * 4, [0.0] * 3, [], ARM)
