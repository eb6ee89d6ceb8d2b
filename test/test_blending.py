"""A re-plan started from the arm's state (iprompt_ros.planning.blending)."""

import numpy as np
import pytest

from iprompt_ros.behaviour.closed_loop import preempting_samples
from iprompt_ros.config.params import PlannerParams
from iprompt_ros.errors import ShapeError
from iprompt_ros.planning.blending import hermite_correction, start_from_state
from iprompt_ros.planning.planner import IProMPPlanner
from iprompt_ros.planning.scene import load_scene

from helpers.optional import require

require('hypothesis')
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

PARAMS = PlannerParams.default()
PLANNER = IProMPPlanner(PARAMS)
HOME = np.array(PARAMS.arm.home_position)
PLAN = PLANNER.plan(HOME, 'target', load_scene('c_iv'))
BLEND = PARAMS.closed_loop.blend_time
HOME_Q = PLAN.joint_positions[0]

vectors = st.lists(st.floats(-0.3, 0.3), min_size=3, max_size=3).map(np.array)


@settings(max_examples=60, deadline=None)
@given(vectors, vectors, st.floats(0.05, 1.0))
def test_the_correction_starts_at_the_offset_and_rate_and_dies_out(offset, rate, blend):
    times = np.linspace(0.0, 2.0, 401)
    value, first, second = hermite_correction(times, offset, rate, blend)
    np.testing.assert_allclose(value[0], offset, atol=1e-12)
    np.testing.assert_allclose(first[0], rate, atol=1e-12)
    after = times >= blend
    assert not value[after].any() and not first[after].any() and not second[after].any()
    # its rate is its value's derivative (a smooth blend, not a jump)
    inside = times < blend - 0.01
    numeric = np.gradient(value[:, 0], times)
    np.testing.assert_allclose(numeric[inside][1:-1], first[inside, 0][1:-1],
                               atol=2e-2 * (np.abs(offset).max() / blend + np.abs(rate).max()))


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-0.5, 0.5), min_size=3, max_size=3).map(np.array))
def test_the_plan_starts_at_the_arms_state_and_is_the_plan_after_the_blend(velocity):
    q0 = PLAN.joint_positions[0]
    blended = start_from_state(PLAN, q0, velocity, BLEND, PLANNER.kinematics)
    np.testing.assert_allclose(blended.joint_positions[0], q0, atol=1e-12)
    np.testing.assert_allclose(blended.joint_velocities[0], velocity, atol=1e-12)
    after = PLAN.times - PLAN.times[0] >= BLEND
    np.testing.assert_array_equal(blended.joint_positions[after], PLAN.joint_positions[after])
    np.testing.assert_array_equal(blended.joint_velocities[after], PLAN.joint_velocities[after])
    np.testing.assert_allclose(blended.positions, PLANNER.kinematics.forward(
        blended.joint_positions), atol=1e-12)
    assert PLANNER.kinematics.within_limits(blended.joint_positions).all()


def test_an_arm_at_the_plans_start_and_speed_gets_the_plan_itself():
    assert start_from_state(PLAN, PLAN.joint_positions[0], PLAN.joint_velocities[0], BLEND,
                            PLANNER.kinematics) is PLAN
    assert start_from_state(PLAN, HOME_Q, np.ones(3), 0.0, PLANNER.kinematics) is PLAN


def test_a_state_that_is_not_a_state_is_refused():
    with pytest.raises(ShapeError):
        start_from_state(PLAN, HOME_Q, [np.nan, 0.0, 0.0], BLEND, PLANNER.kinematics)
    with pytest.raises(ShapeError):
        start_from_state(PLAN, HOME_Q[:2], np.zeros(3), BLEND, PLANNER.kinematics)


@pytest.mark.parametrize('scene_name, fraction', [('c_iv', 0.7), ('fig7b', 0.6)])
def test_a_re_plan_of_a_moving_arm_is_accepted_blended(scene_name, fraction):
    """The issue's find: MP2 re-planned from rest, spliced on at the arm's speed, overloads z.

    The arm on its plan, ``fraction`` of the way; the target has moved 4 mm; the closed loop
    re-conditions MP2 from where the arm is (``closed_loop.replan: rest``).
    """
    import dataclasses

    from iprompt_ros.sim.controller import JointTrajectory
    from iprompt_ros.sim.goal_guard import GoalGuard

    scene = load_scene(scene_name)
    plan = PLANNER.plan(HOME, 'target', scene)
    k = int(np.searchsorted(plan.times, fraction * plan.duration))
    q, velocity = plan.joint_positions[k], plan.joint_velocities[k]
    positions = scene.positions.copy()
    positions[scene.index('target')] += [0.004, 0.0, 0.0]
    rest = PLANNER.plan_rest(PLANNER.kinematics.forward(q)[0], 'target',
                             dataclasses.replace(scene, positions=positions))
    blended = start_from_state(rest, q, velocity, BLEND, PLANNER.kinematics)
    with GoalGuard() as guard:
        guard.set_table_top(scene.table_top_z)
        from_rest = guard.check(JointTrajectory(*preempting_samples(rest)), q, velocity)
        accepted = guard.check(JointTrajectory(*preempting_samples(blended)), q, velocity)
    if scene_name == 'c_iv':
        # on main before the blend: refused, 126 N on scara_z_joint against 120 N
        assert from_rest is not None and from_rest.joint == 0 and from_rest.time < 0.05
    assert accepted is None, accepted
