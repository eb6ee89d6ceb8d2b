"""Hostile trajectories at a running harvester_sim_node, over the action and the topic.

Hypothesis (``hardening.fuzz_cases.fuzz_strategy``) generates FollowJointTrajectory goals and
joint_trajectory messages: plausible trajectories from where the arm is, many valid and near the
speed limits, mixed with wrong, missing, duplicated and unknown joints, NaN / inf / huge values,
empty and oversized point lists (up to 2500 points), decreasing and equal times, huge velocities
and accelerations, negative, zero, infinite and NaN tolerances, negative and huge
goal_time_tolerance, multi-DOF parts, and header stamps in the past and future; cancels and resets
in between. Meanwhile every joint_states message is checked: positions within the joint limits of
config/planner.yaml plus the tracking overshoot of the computed-torque loop
(``fuzz_cases.arm_limits`` derives it from controller.kp in config/harvester_sim.yaml), velocities
within arm.velocity_max plus the loop's velocity swing, efforts within controller.effort_max. The
node must stay up and serve a plain goal afterwards.
"""

from __future__ import annotations

import pytest

pytest.importorskip('rclpy')

from helpers.optional import require  # noqa: E402

require('hypothesis')    # iprompt_ros.testing.fuzz draws the goals with it
from iprompt_ros.testing import fuzz  # noqa: E402


def test_hostile_trajectories_never_drive_the_arm_beyond_its_limits(harness):
    result = fuzz.action_fuzz(harness, examples=500, seconds=60.0)
    print(result.summary())
    assert result.alive, 'harvester_sim_node died'
    assert result.inputs >= 200, result.summary()
    # both sides exercised (a loaded machine fits fewer goals into the time budget: seen 18
    # executed)
    assert (
        result.refused >= 50 and result.executed >= 10
    ), f'one side barely exercised: {result.summary()}'
    assert result.joint_states >= 1000, result.summary()
    assert result.final_goal.startswith('SUCCESSFUL'), result.summary()
    assert not result.escapes, '\n'.join(result.escapes[:10])


# The fuzz's finds, made deterministic.
def test_a_goal_shorter_than_a_physics_step_does_not_kick_the_arm(harness):
    # The spline's acceleration at a step's start was fed forward for the whole step: beyond the
    # speed limits.
    outcome = fuzz.sub_step_kick(harness)
    print(outcome)
    assert outcome['result'] == 'SUCCESSFUL'
    assert max(outcome['ratio']) <= 1.0, f'peak joint speeds {outcome["ratio"]} x arm.velocity_max'


def test_a_goal_into_a_table_top_is_refused_and_the_arm_stays_below_it(harness):
    # Within the joint and speed limits, it pressed the funnel into a table top and swept it off
    # the edge.
    outcome = fuzz.table_slam(harness)
    print(outcome)
    assert outcome['result'] == 'INVALID_GOAL' and 'table top' in outcome['error_string'], outcome
    assert outcome['highest_z'] < 0.39 and max(outcome['ratio']) <= 1.0, outcome
