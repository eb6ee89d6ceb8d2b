"""Hostile trajectories at a running harvester_sim_node, over the action and the topic.

Hypothesis (``hardening.fuzz_strategy``) generates FollowJointTrajectory goals and joint_trajectory messages:
plausible trajectories from where the arm is, many valid and near the speed limits, mixed with wrong,
missing, duplicated and unknown joints, NaN / inf / huge values, empty and oversized point lists (up to 2500
points), decreasing and equal times, huge velocities and accelerations, negative, zero, infinite and NaN
tolerances, negative and huge goal_time_tolerance, multi-DOF parts, and header stamps in the past and future;
cancels and resets in between. Meanwhile every joint_states message is checked: positions within the joint
limits of config/planner.yaml plus the tracking overshoot of the computed-torque loop (``hardening.arm_limits``
derives it from controller.kp in config/harvester_sim.yaml), velocities within arm.velocity_max plus the
loop's velocity swing, efforts within controller.effort_max. The node must stay up and serve a plain goal
afterwards.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import pytest

pytest.importorskip('rclpy')
pytest.importorskip('hypothesis')

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'bench'))
import hardening  # noqa: E402


#: Bugs the fuzz found; KICK and TABLE are pinned by deterministic tests below.
#: KICK: hardening.controller_kicks tells, in-process, whether it is still there; until it is fixed the fuzz's
#: free-space escapes are expected failures and its test must fail, once fixed both must pass.
KICK = ('the effort controller feeds forward the spline acceleration at the start of each physics step for the '
        'whole step: a valid goal with points closer than a step kicks the arm beyond its speed limit (fix: '
        'EffortController._precompute bounds the feed-forward by the mean acceleration of each step)')
#: CLIP: hardening.controller_clips tells whether the controller still accepts trajectories whose interpolation
#: leaves the joint limits (and clips its reference); free-space escapes are expected failures meanwhile too.
CLIP = ('the controller accepts trajectories whose interpolation leaves the joint limits and clips its reference '
        'there: stopped dead by the clip and the hard stop, the arm rebounds beyond its speed limit (fix: '
        'trajectory_goals.check_speeds refuses an interpolation beyond position_min/max)')
#: TABLE: escapes with the arm on, or just off, a table top (hardening.TABLE_WINDOW) are expected failures
#: until the controller keeps the arm out of the tables; remove the marker of its test then.
TABLE = ('goals within the joint and speed limits can drive the funnel into a table top: pressed into it at the '
         'full effort and sliding off its edge, joints reach several times their speed limits, and the goal '
         'still succeeds (the controller checks no workspace)')


@pytest.fixture
def harness(ros_domain, ros_context, tmp_path):
    h = hardening.Harness(tmp_path, domain=ros_domain, context=ros_context)
    yield h
    h.close(echo=True)


def test_hostile_trajectories_never_drive_the_arm_beyond_its_limits(harness):
    result = hardening.action_fuzz(harness, examples=500, seconds=60.0)
    print(result.summary())
    assert result.alive, 'harvester_sim_node died'
    assert result.inputs >= 200, result.summary()
    # both sides exercised (a loaded machine fits fewer goals into the time budget: seen 18 executed)
    assert result.refused >= 50 and result.executed >= 10, f'one side barely exercised: {result.summary()}'
    assert result.joint_states >= 1000, result.summary()
    assert result.final_goal.startswith('SUCCESSFUL'), result.summary()
    known = [reason for reason, present in ((KICK, hardening.controller_kicks()), (CLIP, hardening.controller_clips()))
             if present]
    if result.escapes and known:
        pytest.xfail(f'{" / ".join(known)}; {len(result.escapes)} joint states beyond the bounds, e.g. '
                     f'{result.escapes[0]}')
    assert not result.escapes, '\n'.join(result.escapes[:10])
    if result.table_escapes:
        pytest.xfail(f'{TABLE}; {len(result.table_escapes)} joint states, e.g. {result.table_escapes[0]}')


@pytest.mark.xfail('hardening.controller_kicks()', reason=KICK, strict=True)
def test_a_goal_shorter_than_a_physics_step_does_not_kick_the_arm(harness):
    outcome = hardening.sub_step_kick(harness)      # the fuzz's find, made deterministic
    print(outcome)
    assert outcome['result'] == 'SUCCESSFUL'
    assert max(outcome['ratio']) <= 1.0, f'peak joint speeds {outcome["ratio"]} x arm.velocity_max'
