"""Table guard (iprompt_ros.sim.workspace): the arm's reference checked against the table tops."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from iprompt_ros.sim.controller import JointTrajectory
from iprompt_ros.sim.workspace import TableGuard

TABLE_TOP = 0.4


@pytest.fixture(scope='module')
def guard():
    with TableGuard() as g:
        g.set_table_top(TABLE_TOP)
        yield g


def sweep(z: float) -> JointTrajectory:
    """The action fuzz's find: the funnel swept at height z under the table in front and off its edge."""
    return JointTrajectory([2.5, 4.145], [[z, 2.529, 3.027], [z, 0.473, 1.515]])


def test_a_sweep_into_the_table_top_is_found(guard):
    home = guard.world.home
    contact = guard.first_contact(sweep(0.51), home, np.zeros(3))
    assert contact is not None and contact.distance < guard.clearance
    assert 0.0 < contact.time < 2.5        # on the way up, before the first point
    assert guard.distance(contact.positions) == pytest.approx(contact.distance)


def test_a_sweep_below_the_table_is_clear(guard):
    assert guard.first_contact(sweep(0.3), guard.world.home, np.zeros(3)) is None


def test_without_tables_nothing_is_in_the_way():
    with TableGuard() as bare:
        assert bare.first_contact(sweep(0.51), bare.world.home, np.zeros(3)) is None


def test_the_table_height_follows_the_scene():
    with TableGuard() as g:
        g.set_table_top(0.6)
        assert g.first_contact(sweep(0.51), g.world.home, np.zeros(3)) is None
        g.set_table_top(0.45)
        assert g.first_contact(sweep(0.51), g.world.home, np.zeros(3)) is not None


@settings(max_examples=200, deadline=None)
@given(st.floats(0.0, 1.0), st.floats(0.0, 1.0), st.floats(0.0, 1.0))
def test_the_height_shortcut_skips_no_pose_near_a_table(guard, z, shoulder, elbow):
    # first_contact asks pybullet only where the arm's highest point reaches the table's underside
    low, high = guard.world.kinematics.lower, guard.world.kinematics.upper
    q = low + np.array([z, shoulder, elbow]) * (high - low)
    highest = max(guard._fixed_top, q[0] + guard._carried_top)
    if highest < TABLE_TOP - guard.clearance:
        assert guard.distance(q) == np.inf
