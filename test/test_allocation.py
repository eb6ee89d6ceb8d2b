"""Target allocation between two arms (behaviour.allocation): its properties, with hypothesis."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from iprompt_ros.behaviour.allocation import (ASSIGNED, FAILED, OUT_OF_REACH, REASONS, TOO_CLOSE,
                                              WAITING, AllocationSettings, ArmModel, ArmState,
                                              allocate, apart, footprint, pick_duration, reachable)
from iprompt_ros.config.arms import robot_arms
from iprompt_ros.config.params import PlannerParams, RobotArmsParams
from iprompt_ros.planning.kinematics import ScaraKinematics

from helpers.optional import require

require('hypothesis')
from hypothesis import given  # noqa: E402
from hypothesis import settings as hyp_settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

PLANNER = PlannerParams.default()
CONFIG = RobotArmsParams.default()
SETTINGS = AllocationSettings(separation=CONFIG.allocation.separation,
                              max_attempts=CONFIG.allocation.max_attempts,
                              approach_offset=PLANNER.promp.approach_offset,
                              approach_speed=PLANNER.timing.push_speed_max,
                              pick_overhead=CONFIG.allocation.pick_overhead,
                              still_separation=(CONFIG.allocation.separation
                                                - PLANNER.sip.cluster_radius))
#: The two-arm robot of config/arms.yaml (left arm mirrored).
ARMS = tuple(ArmModel(a.name, a.mount, ScaraKinematics(a.arm)) for a in robot_arms(
    dataclasses.replace(CONFIG.arms, count=2), PLANNER))


def test_the_separation_is_derived_from_the_cluster_radius_and_the_funnel():
    assert SETTINGS.separation == pytest.approx(2 * PLANNER.sip.cluster_radius
                                                + PLANNER.gripper.opening_radius)
    assert [a.name for a in ARMS] == ['left_arm', 'right_arm'] and ARMS[0].mount[0] < 0


HOME = np.asarray(PLANNER.arm.home_position)

coordinate = st.floats(-0.7, 0.7, allow_nan=False)
fruit = st.tuples(coordinate, st.floats(0.0, 0.5), st.floats(0.05, 0.45))


def _fruits(points):
    return [f'f{i}' for i in range(len(points))], np.array(points, dtype=float).reshape(-1, 3)


def _idle(arm):
    return ArmState(position=arm.mount + HOME)


@st.composite
def situations(draw):
    """Fruits, what each arm is doing (idle or busy on one of the fruits), failure counts."""
    points = draw(st.lists(fruit, min_size=0, max_size=12))
    ids, positions = _fruits(points)
    states = []
    taken = set()
    for arm in ARMS:
        reach = np.flatnonzero(reachable(arm, positions, SETTINGS)) if len(ids) else []
        choices = [i for i in reach if i not in taken]
        if choices and draw(st.booleans()):
            i = draw(st.sampled_from(choices))
            taken.add(i)
            states.append(ArmState(position=positions[i], busy_until=draw(st.floats(0.0, 5.0)),
                                   target=ids[i], start=arm.mount + HOME))
        else:
            states.append(_idle(arm))
    failures = {(arm.name, f): draw(st.integers(0, 3)) for arm in ARMS for f in ids
                if draw(st.booleans())}
    return ids, positions, states, failures


def _spans(ids, positions, states, decisions):
    """Each arm's footprint after the allocation, and whether it works.

    The footprint is its new fruit's, or the one it stands on; it works with a new fruit or one
    under way.
    """
    spans, working = [], []
    for arm, state in zip(ARMS, states):
        new = [d for d in decisions if d.new and d.arm == arm.name]
        if new:
            spans.append(footprint(arm, state.position, positions[ids.index(new[0].fruit_id)],
                                   SETTINGS))
        else:
            spans.append(footprint(arm, state.start if state.start is not None
                                   else state.position, state.position, SETTINGS))
        working.append(bool(new) or state.target is not None)
    return spans, working


@hyp_settings(max_examples=150, deadline=None)
@given(situations())
def test_every_fruit_gets_one_decision_and_no_fruit_is_assigned_twice(case):
    ids, positions, states, failures = case
    decisions = allocate(ids, positions, ARMS, states, 1.0, SETTINGS, failures)
    assert [d.fruit_id for d in decisions] == ids
    assert all(d.reason in REASONS for d in decisions)
    new = [d for d in decisions if d.new]
    assert len({d.fruit_id for d in new}) == len(new)
    assert len({d.arm for d in new}) == len(new)        # one new fruit per arm at most
    for arm, state in zip(ARMS, states):
        mine = [d for d in decisions if d.reason == ASSIGNED and d.arm == arm.name]
        assert len(mine) <= 1                           # an arm works on one fruit at a time
        if state.target is not None:
            assert [d.fruit_id for d in mine] == [state.target] and not mine[0].new


@hyp_settings(max_examples=150, deadline=None)
@given(situations())
def test_no_arm_is_sent_out_of_reach_nor_to_a_fruit_it_failed_on_too_often(case):
    ids, positions, states, failures = case
    decisions = allocate(ids, positions, ARMS, states, 1.0, SETTINGS, failures)
    by_name = {arm.name: arm for arm in ARMS}
    for d in decisions:
        i = ids.index(d.fruit_id)
        reach = [reachable(arm, positions[i:i + 1], SETTINGS)[0] for arm in ARMS]
        if d.new:
            arm = by_name[d.arm]
            assert reachable(arm, positions[i:i + 1], SETTINGS)[0]
            assert failures.get((d.arm, d.fruit_id), 0) < SETTINGS.max_attempts
        if d.reason == OUT_OF_REACH:
            assert not any(reach)
        if d.reason == FAILED:
            assert all(failures.get((arm.name, d.fruit_id), 0) >= SETTINGS.max_attempts
                       for arm, r in zip(ARMS, reach) if r)


@hyp_settings(max_examples=150, deadline=None)
@given(situations())
def test_the_arms_footprints_stay_ordered_and_separated(case):
    ids, positions, states, failures = case
    # States the allocation made: both arms working apart (or idle at home), as in a run.
    states = [s if s.target is None else _idle(arm) for arm, s in zip(ARMS, states)]
    decisions = allocate(ids, positions, ARMS, states, 1.0, SETTINGS, failures)
    (left, right), working = _spans(ids, positions, states, decisions)
    if all(working):
        assert apart(left, True, right, SETTINGS.separation), (left, right)
    elif any(working):      # one stands idle: it pushes no fruit, its links need less room
        assert apart(left, True, right, SETTINGS.still_gap), (left, right)


#: Between the arms, 0.15 m right of the left arm's base: reached by both.
BETWEEN = np.array([[-0.05, 0.25, 0.26]])


def test_an_arm_standing_idle_holds_the_other_back_only_by_its_links():
    # R9: the left arm gave up on the fruit and stands at home; the right arm's pick of it
    # comes 0.11 m from the left arm's links, within the separation of two working arms (0.13)
    # but not within still_separation (0.08): the right arm takes it.
    ids, positions = _fruits(BETWEEN)
    assert all(reachable(arm, positions, SETTINGS)[0] for arm in ARMS)
    gave_up = {('left_arm', 'f0'): SETTINGS.max_attempts}
    idle = [_idle(arm) for arm in ARMS]
    decision, = allocate(ids, positions, ARMS, idle, 0.0, SETTINGS, gave_up)
    assert (decision.reason, decision.arm, decision.new) == (ASSIGNED, 'right_arm', True)
    # ... as when the left arm may take nothing (its planner dead) ...
    decision, = allocate(ids, positions, ARMS, idle, 0.0, SETTINGS, available=[False, True])
    assert (decision.reason, decision.arm, decision.new) == (ASSIGNED, 'right_arm', True)
    # ... but not when the left arm is on its way home from the middle: it moves
    homing = dataclasses.replace(idle[0], start=np.array([-0.1, 0.26, 0.3]))
    decision, = allocate(ids, positions, ARMS, [homing, idle[1]], 0.0, SETTINGS, gave_up)
    assert (decision.reason, decision.arm) == (TOO_CLOSE, 'right_arm')
    # without still_separation an idle arm holds the room of a working one
    working_gap = dataclasses.replace(SETTINGS, still_separation=None)
    assert working_gap.still_gap == SETTINGS.separation
    decision, = allocate(ids, positions, ARMS, idle, 0.0, working_gap, gave_up)
    assert (decision.reason, decision.arm) == (TOO_CLOSE, 'right_arm')


@hyp_settings(max_examples=60, deadline=None)
@given(st.lists(fruit, min_size=1, max_size=12), st.integers(0, 2**31 - 1))
def test_a_run_of_allocations_ends_with_every_pickable_fruit_picked_or_dropped(points, seed):
    """Allocate, 'pick' (fail at random), repeat.

    Every fruit ends picked, out of reach, blocked or failed on max_attempts times by every arm
    that reaches it; never an endless retry.
    """
    rng = np.random.default_rng(seed)
    ids, positions = _fruits(points)
    hanging = dict(zip(ids, positions))
    failures: dict = {}
    states = [_idle(arm) for arm in ARMS]
    for _ in range(4 * len(ids) * SETTINGS.max_attempts + 2):
        names = list(hanging)
        decisions = allocate(names, np.array([hanging[f] for f in names]).reshape(-1, 3), ARMS,
                             states, 0.0, SETTINGS, failures)
        new = [d for d in decisions if d.new]
        if not new:
            break
        for d in new:
            a = [arm.name for arm in ARMS].index(d.arm)
            if rng.random() < 0.5:
                failures[(d.arm, d.fruit_id)] = failures.get((d.arm, d.fruit_id), 0) + 1
            else:
                del hanging[d.fruit_id]
            states[a] = ArmState(position=positions[ids.index(d.fruit_id)])
    else:
        pytest.fail('the allocation never settled')
    assert all(count <= SETTINGS.max_attempts for count in failures.values())
    for d in decisions:
        assert d.reason in (OUT_OF_REACH, FAILED, TOO_CLOSE, WAITING)


def test_a_fruit_reachable_by_both_goes_to_the_arm_that_finishes_it_first():
    ids, positions = _fruits([[0.0, 0.3, 0.3]])
    assert all(reachable(arm, positions, SETTINGS)[0] for arm in ARMS)
    idle = [_idle(arm) for arm in ARMS]
    # right arm already stands next to it: it is quicker
    near = dataclasses.replace(idle[1], position=np.array([0.15, 0.3, 0.3]))
    decision, = allocate(ids, positions, ARMS, [idle[0], near], 0.0, SETTINGS)
    assert (decision.reason, decision.arm, decision.new) == (ASSIGNED, 'right_arm', True)
    # ... unless it is busy long enough that the left one finishes first
    busy = dataclasses.replace(near, position=np.array([0.3, 0.3, 0.3]), busy_until=30.0,
                               target='elsewhere')
    decision, = allocate(ids, positions, ARMS, [idle[0], busy], 0.0, SETTINGS)
    assert (decision.reason, decision.arm) == (ASSIGNED, 'left_arm')
    durations = [pick_duration(arm, s.position, positions, SETTINGS)[0]
                 for arm, s in zip(ARMS, [idle[0], near])]
    assert durations[1] < durations[0]


def test_two_fruits_of_one_cluster_are_never_worked_on_at_once():
    ids, positions = _fruits([[0.0, 0.3, 0.3], [0.03, 0.3, 0.3]])
    decisions = allocate(ids, positions, ARMS, [_idle(arm) for arm in ARMS], 0.0, SETTINGS)
    assert sum(d.new for d in decisions) == 1
    assert {d.reason for d in decisions} == {ASSIGNED, TOO_CLOSE}


def test_a_fruit_failed_on_max_attempts_times_is_dropped_with_the_reason():
    ids, positions = _fruits([[-0.45, 0.3, 0.3]])         # the left arm's only
    failures = {('left_arm', 'f0'): SETTINGS.max_attempts}
    decision, = allocate(ids, positions, ARMS, [_idle(arm) for arm in ARMS], 0.0, SETTINGS,
                         failures)
    assert (decision.reason, decision.arm, decision.new) == (FAILED, 'left_arm', False)
    decision, = allocate(ids, positions, ARMS, [_idle(arm) for arm in ARMS], 0.0, SETTINGS,
                         {('left_arm', 'f0'): SETTINGS.max_attempts - 1})
    assert decision.reason == ASSIGNED


def test_out_of_reach_and_bad_shapes():
    ids, positions = _fruits([[2.0, 0.3, 0.3]])
    decision, = allocate(ids, positions, ARMS, [_idle(arm) for arm in ARMS], 0.0, SETTINGS)
    assert (decision.reason, decision.arm) == (OUT_OF_REACH, '')
    with pytest.raises(ValueError, match='shape'):
        allocate(['a'], np.zeros((1, 2)), ARMS, [_idle(arm) for arm in ARMS], 0.0, SETTINGS)
    assert allocate([], np.zeros((0, 3)), ARMS, [_idle(arm) for arm in ARMS], 0.0, SETTINGS) == []
