"""Goal guard (iprompt_ros.sim.goal_guard): references checked against table tops and efforts."""

import numpy as np
import pytest

from iprompt_ros.sim.controller import JointTrajectory
from iprompt_ros.sim.goal_guard import GoalGuard

from helpers.optional import require

require('hypothesis')
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

TABLE_TOP = 0.4


@pytest.fixture(scope='module')
def guard():
    with GoalGuard() as g:
        g.set_table_top(TABLE_TOP)
        yield g


def sweep(z: float) -> JointTrajectory:
    """Return the action fuzz's find.

    The funnel is swept at height z under the table in front and off its edge.
    """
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
    with GoalGuard() as bare:
        assert bare.first_contact(sweep(0.51), bare.world.home, np.zeros(3)) is None


def test_the_table_height_follows_the_scene():
    with GoalGuard() as g:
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


def test_a_reference_the_efforts_cannot_follow_is_found(guard):
    # The fuzz's find: a fast arm stopped within a few milliseconds by a new goal's first segment.
    home, vmax = guard.world.home, np.asarray(guard.world.arm.velocity_max)
    moving = np.array([0.0, -0.85, -0.6]) * vmax
    abrupt = JointTrajectory([0.004, 0.3], [home + moving * 0.0012, home])
    overload = guard.first_overload(abrupt, home, moving)
    assert (
        overload is not None and abs(overload.effort) > overload.allowed and overload.time < 0.01
    )
    # The same stop over half a second is within the efforts, and so is holding against gravity.
    assert guard.first_overload(JointTrajectory([0.5], [home]), home, moving) is None
    assert guard.first_overload(JointTrajectory([1.0], [home]), home, np.zeros(3)) is None


def test_the_planners_references_are_within_the_allowed_efforts(guard):
    from iprompt_ros.config.params import PlannerParams
    from iprompt_ros.config.resources import config_path
    from iprompt_ros.planning.planner import IProMPPlanner
    from iprompt_ros.planning.scene import Scene

    params = PlannerParams.default()
    planner = IProMPPlanner(params)
    for name in ('c_iv', 'fig7b'):
        scene = Scene.from_yaml(config_path('scenes', f'{name}.yaml'))
        plan = planner.plan(
            np.asarray(params.arm.home_position),
            scene.ids[int(np.flatnonzero(scene.ripe)[0])],
            scene,
        )
        start = plan.joint_positions[0]
        assert (
            guard.first_overload(JointTrajectory.from_path(plan), start, np.zeros(3)) is None
        ), name
