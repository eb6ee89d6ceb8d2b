"""The allocator's state machine, the fruits' names, the way home and the wiring, without ROS.

The state machine is iprompt_ros.behaviour.dispatch.Dispatcher; the two-arm wiring helpers are
those of iprompt_ros.config.arms.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from iprompt_ros.bag.params import RecorderParams
from iprompt_ros.behaviour.allocation import (ASSIGNED, FAILED, OUT_OF_REACH, REASONS, TOO_CLOSE,
                                              WAITING, AllocationSettings, ArmModel, Decision,
                                              allocate)
from iprompt_ros.behaviour.dispatch import (ACTIVITIES, HOMING, IDLE, PICKING, STARTING,
                                            Dispatcher, home_trajectory)
from iprompt_ros.config.arms import parameter_file, robot_arms, robot_topics
from iprompt_ros.config.params import PlannerNodeParams, PlannerParams, RobotArmsParams
from iprompt_ros.planning.kinematics import ScaraKinematics

PLANNER = PlannerParams.default()
CONFIG = RobotArmsParams.default()
SETTINGS = AllocationSettings(CONFIG.allocation.separation, CONFIG.allocation.max_attempts,
                              PLANNER.promp.approach_offset, PLANNER.timing.push_speed_max,
                              CONFIG.allocation.pick_overhead,
                              CONFIG.allocation.separation - PLANNER.sip.cluster_radius)
ROBOT = robot_arms(dataclasses.replace(CONFIG.arms, count=2), PLANNER)
ARMS = [ArmModel(a.name, a.mount, ScaraKinematics(a.arm)) for a in ROBOT]
LEFT, RIGHT = 0, 1


def _dispatcher(fruits, available=(True, True)) -> Dispatcher:
    d = Dispatcher(ARMS, SETTINGS, gate=PLANNER.sip.cluster_radius, timeout=5.0)
    for a, ok in enumerate(available):
        d.set_available(a, ok)
    d.observe(np.array(fruits, dtype=float).reshape(-1, 3))
    return d


def _start(d: Dispatcher, now: float = 0.0, wall: float = 0.0):
    """Allocate, then send the frames a planner needs before it is asked, and allocate again."""
    first = d.step(now, wall)
    for _ in range(d.frames_before_pick):
        for a in range(len(ARMS)):
            d.frame_sent(a)
    return first, d.step(now, wall)


def test_a_fruit_is_picked_by_one_arm_and_never_given_again_once_cut():
    d = _dispatcher([[-0.35, 0.26, 0.3], [0.35, 0.26, 0.3]])
    first, second = _start(d)
    given = {dec.fruit_id: dec.arm for dec in first.decisions if dec.new}
    assert given == {'ripe_0': 'left_arm', 'ripe_1': 'right_arm'}
    assert d.ripe_for(LEFT) == ['ripe_0'] and d.ripe_for(RIGHT) == ['ripe_1']
    assert sorted(second.pick) == [LEFT, RIGHT] and not second.home
    d.answered(LEFT, True, 'picking ripe_0', 0.1)
    assert d.tasks[LEFT].activity == PICKING
    d.reported(LEFT, True)
    # the cut fruit is still detected for a frame: it is not given to anyone again
    d.observe(np.array([[-0.35, 0.26, 0.3], [0.35, 0.26, 0.3]]))
    step = d.step(1.0, 1.0)
    assert not any(dec.new for dec in step.decisions)
    assert [dec.fruit_id for dec in step.decisions] == ['ripe_1']
    assert d.picked == ['ripe_0'] and d.assignments == [('ripe_0', 'left_arm'),
                                                        ('ripe_1', 'right_arm')]


def test_failures_count_against_the_arm_and_end_with_the_fruit_dropped():
    d = _dispatcher([[-0.35, 0.26, 0.3]])
    for attempt in range(SETTINGS.max_attempts):
        _, step = _start(d, wall=10.0 * attempt)
        assert step.pick == [LEFT], attempt
        if attempt == 0:
            d.answered(LEFT, False, 'planning failed (see the log)', 0.0)   # a refusal counts
        else:
            d.answered(LEFT, True, 'picking', 10.0 * attempt)
            d.reported(LEFT, False)                                      # so does a miss
    assert d.failures == {('left_arm', 'ripe_0'): SETTINGS.max_attempts}
    step = d.step(100.0, 100.0)
    assert [(dec.reason, dec.new) for dec in step.decisions] == [(FAILED, False)]
    assert step.finished and not step.pick


def test_not_now_answers_are_asked_again_and_a_silent_pick_times_out():
    d = _dispatcher([[-0.35, 0.26, 0.3]])             # the left arm's only
    _start(d)
    d.answered(LEFT, False, 'a pick is in progress (ripe_0)', 0.0)
    assert d.tasks[LEFT].activity == STARTING and not d.failures
    _, step = _start(d, wall=1.0)
    assert step.pick == [LEFT]
    d.answered(LEFT, True, 'picking', 1.0)
    step = d.step(2.0, 1.0 + d.timeout + 0.1)        # no pick report within the timeout
    # the planner's silence, not the fruit's failure: not charged, the arm given nothing more
    assert not d.failures and not d.ready(LEFT) and d.available[LEFT]
    assert d.tasks[LEFT].activity == IDLE and d.assignments == [('ripe_0', 'left_arm')]
    assert [(dec.reason, dec.arm) for dec in step.decisions] == [(WAITING, 'left_arm')]
    assert step.finished                             # the only arm that reaches it gave it up
    # its pick ends late with a cut: the fruit is cut and the planner lives
    d.reported(LEFT, True)
    assert d.picked == ['ripe_0'] and d.ready(LEFT) and d.tasks[LEFT].picked == 1


@pytest.mark.parametrize('message', [
    'waiting for the first joint_states',
    'action server /left_arm/scara_arm_controller/follow_joint_trajectory is not available',
])
def test_a_planner_still_starting_is_asked_again_not_charged(message):
    """A CI run gave up an arm's first fruit: its controller came up after its planner."""
    d = _dispatcher([[-0.35, 0.26, 0.3]])
    _start(d)
    d.answered(LEFT, False, message, 0.0)
    assert d.tasks[LEFT].activity == STARTING and not d.failures


def test_a_silent_planner_is_given_nothing_and_its_fruit_goes_to_the_other_arm_uncharged():
    # R9: the left planner SIGKILLed or SIGSTOPped, its service still in the graph. The fruit
    # between the arms is the left arm's (it finishes it first) until its planner leaves the
    # request unanswered; then the right arm takes it, the left one standing at home.
    for silence in ('unanswered', 'timeout'):
        d = _dispatcher([[-0.05, 0.25, 0.26]])
        _, step = _start(d)
        assert step.pick == [LEFT] and d.tasks[LEFT].fruit == 'ripe_0'
        if silence == 'unanswered':
            d.unanswered(LEFT)                       # a synchronous turn's wait ran out
            wall = 1.0
        else:
            wall = d.timeout + 0.1                   # no answer at all
        step = d.step(1.0, wall)
        assert not d.failures and d.tasks[LEFT].failed == 0, silence
        assert not d.ready(LEFT) and d.available[LEFT], silence
        new, = [dec for dec in step.decisions if dec.new]
        assert (new.fruit_id, new.arm) == ('ripe_0', 'right_arm'), silence
        assert not step.finished and not step.home    # the left arm is home already
        _, step = _start(d, 1.0, wall)
        assert step.pick == [RIGHT]
        d.answered(RIGHT, True, 'picking ripe_0', wall)
        d.reported(RIGHT, True)
        d.observe(np.zeros((0, 3)))
        assert d.step(2.0, wall + 1.0).finished and d.picked == ['ripe_0'], silence
    # a late answer says the planner lives again
    d.answered(LEFT, False, 'no ripe fruit detected', wall + 2.0)
    assert d.ready(LEFT)
    # a planner gone from the graph and back is a new one, not silent
    d = _dispatcher([[-0.05, 0.25, 0.26]])
    _start(d)
    d.unanswered(LEFT)
    d.set_available(LEFT, False)
    d.set_available(LEFT, True)
    assert d.ready(LEFT)


def test_a_late_acceptance_takes_up_the_pick_unless_the_fruit_went_on():
    d = _dispatcher([[-0.35, 0.26, 0.3]])             # the left arm's only
    _start(d)
    d.unanswered(LEFT)
    d.answered(LEFT, True, 'picking ripe_0', 3.0)     # SIGCONT: it answers after all
    assert d.ready(LEFT) and d.tasks[LEFT].activity == PICKING and d.tasks[LEFT].fruit == 'ripe_0'
    d.reported(LEFT, True)
    assert d.picked == ['ripe_0'] and not d.failures
    d = _dispatcher([[-0.05, 0.25, 0.26]])            # both reach it
    _start(d)
    d.unanswered(LEFT)
    d.step(1.0, 1.0)
    assert d.tasks[RIGHT].fruit == 'ripe_0'
    d.answered(LEFT, True, 'picking ripe_0', 2.0)     # the right arm has it: not taken twice
    assert d.tasks[LEFT].activity == IDLE and d.ready(LEFT)


def test_finished_means_every_fruit_left_is_settled_with_its_reason():
    d = _dispatcher([[-0.05, 0.25, 0.26]], available=(True, True))
    assert d.settled(Decision('f', FAILED, 'left_arm'))
    assert d.settled(Decision('f', OUT_OF_REACH))
    assert not d.settled(Decision('f', WAITING, 'right_arm'))     # it will take it
    d.set_available(RIGHT, False)
    assert d.settled(Decision('f', WAITING, 'right_arm'))         # it gave it up: no planner
    # held back by an arm at home, which can go no further: given up with the reason
    assert d.settled(Decision('f', TOO_CLOSE, 'right_arm'))
    d.set_position(LEFT, np.array([-0.05, 0.26, 0.3]))
    assert not d.settled(Decision('f', TOO_CLOSE, 'right_arm'))   # it is to go home first
    # the left arm gave up on the fruit between them, the right arm at home: the right arm
    # takes it, and the row is finished only once it is cut
    d = _dispatcher([[-0.05, 0.25, 0.26]])
    d.failures[('left_arm', 'ripe_0')] = SETTINGS.max_attempts
    step = d.step(0.0, 0.0)
    assert [(dec.reason, dec.arm, dec.new) for dec in step.decisions] == [
        (ASSIGNED, 'right_arm', True)] and not step.finished


def test_an_idle_arm_in_the_other_ones_way_is_sent_home():
    # The left arm stands where it picked near the middle; the right arm's only fruit is next to
    # it: the left arm goes home, and then the right arm gets the fruit.
    d = _dispatcher([[0.08, 0.26, 0.3]], available=(True, True))
    d.failures[('left_arm', 'ripe_0')] = SETTINGS.max_attempts     # the left arm gave up on it
    d.set_position(LEFT, np.array([-0.02, 0.26, 0.3]))
    step = d.step(0.0, 0.0)
    assert [(dec.reason, dec.arm) for dec in step.decisions] == [(TOO_CLOSE, 'right_arm')]
    assert step.home == [LEFT] and d.tasks[LEFT].activity == HOMING and not step.finished
    d.homed(LEFT)
    d.set_position(LEFT, d.homes[LEFT])
    step = d.step(1.0, 1.0)
    assert [(dec.reason, dec.arm, dec.new) for dec in step.decisions] == [
        (ASSIGNED, 'right_arm', True)]


def test_an_idle_arm_with_nothing_left_goes_home_and_one_at_home_stays():
    d = _dispatcher([[0.35, 0.26, 0.3]])
    d.set_position(LEFT, np.array([-0.3, 0.26, 0.3]))
    step = d.step(0.0, 0.0)
    assert step.home == [LEFT]
    assert d.tasks[RIGHT].activity == STARTING        # the right arm at home was given the fruit


def test_a_planner_gone_gives_its_fruit_back_and_the_other_arm_takes_it():
    d = _dispatcher([[0.0, 0.26, 0.3]])               # both arms reach it
    step = d.step(0.0, 0.0)
    first, = [dec for dec in step.decisions if dec.new]
    a = [arm.name for arm in ARMS].index(first.arm)
    d.set_available(a, False)                         # its planner died before it was asked
    assert d.tasks[a].activity == IDLE
    step = d.step(0.1, 0.1)
    again, = [dec for dec in step.decisions if dec.new]
    assert again.arm != first.arm
    # a fruit only the arm without a planner reaches waits for it, and the run is finished
    d = _dispatcher([[-0.45, 0.26, 0.3]], available=(False, True))
    step = d.step(0.0, 0.0)
    assert [(dec.reason, dec.arm) for dec in step.decisions] == [(WAITING, 'left_arm')]
    assert step.finished


def test_allocate_gives_no_fruit_to_an_unavailable_arm_but_keeps_its_footprint():
    ids, positions = ['f0'], np.array([[0.0, 0.26, 0.3]])
    states = Dispatcher(ARMS, SETTINGS, 0.05, 5.0).states()
    decision, = allocate(ids, positions, ARMS, states, 0.0, SETTINGS, available=[True, False])
    assert (decision.arm, decision.new) == ('left_arm', True)
    with pytest.raises(ValueError, match='availability'):
        allocate(ids, positions, ARMS, states, 0.0, SETTINGS, available=[True])


def test_the_names_keep_through_small_moves_and_new_fruits_are_named():
    d = Dispatcher(ARMS, SETTINGS, gate=0.05, timeout=5.0)
    d.observe(np.array([[0.0, 0.3, 0.3], [0.1, 0.3, 0.3]]))
    assert list(d.fruits) == ['ripe_0', 'ripe_1']
    # the first one gone, the second pushed by 2 cm, a new one far away
    naming = d.observe(np.array([[0.5, 0.3, 0.3], [0.12, 0.3, 0.3]]))
    assert list(d.fruits) == ['ripe_2', 'ripe_1'] and naming.new == ['ripe_2']
    assert d.fruits['ripe_1'] == pytest.approx([0.12, 0.3, 0.3])
    # the first one back after a frame without it: it kept its name
    d.observe(np.array([[0.0, 0.3, 0.3], [0.12, 0.3, 0.3], [0.5, 0.3, 0.3]]))
    assert list(d.fruits) == ['ripe_0', 'ripe_1', 'ripe_2']


ROW_OF_FOUR = np.array([[-0.35, 0.26, 0.3], [-0.2, 0.26, 0.3], [0.2, 0.26, 0.3],
                        [0.35, 0.26, 0.3]])


def _run_with_two_detectors(offset, frames: int = 200) -> tuple[Dispatcher, list[str]]:
    """Pick a row whose frames come from two detectors in turn, the second off by ``offset``.

    The planners are modelled: a pick is taken when the planner's latest frame shows its fruit
    ripe (else "no ripe fruit detected"), and cuts three frames later. Returns the dispatcher and
    the frames at which an arm's fruit was missing from its planner's ripe detections.
    """
    d = Dispatcher(ARMS, SETTINGS, gate=PLANNER.sip.cluster_radius, timeout=5.0)
    for a in range(len(ARMS)):
        d.set_available(a, True)
    hanging = list(range(len(ROW_OF_FOUR)))
    cut_at: dict[int, tuple[int, str]] = {}
    seen_ripe = [False, False]
    missing = []
    for k in range(frames):
        ripe = ROW_OF_FOUR[hanging] + (offset if k % 2 else 0.0)
        d.observe(ripe)
        for a in range(len(ARMS)):
            seen_ripe[a] = bool(d.ripe_for(a))
            if d.tasks[a].activity in (STARTING, PICKING) and not seen_ripe[a]:
                missing.append(f'frame {k}: {ARMS[a].name} {d.tasks[a].fruit}')
            d.frame_sent(a)
        for a, (at, fruit) in list(cut_at.items()):
            if k >= at:
                del cut_at[a]
                position = d.tasks[a].target
                hanging = [i for i in hanging
                           if np.linalg.norm(ROW_OF_FOUR[i] - position) > 0.03
                           and np.linalg.norm(ROW_OF_FOUR[i] + offset - position) > 0.03]
                d.reported(a, True)
        step = d.step(0.1 * k, 0.1 * k)
        for a in step.pick:
            if seen_ripe[a]:
                d.answered(a, True, f'picking {d.tasks[a].fruit}', 0.1 * k)
                cut_at[a] = (k + 3, d.tasks[a].fruit)
            else:
                d.answered(a, False, 'no ripe fruit detected', 0.1 * k)
        if step.finished and not hanging:
            break
    return d, missing


@pytest.mark.parametrize('offset', [[0.06, 0.0, 0.0], [0.0, 0.045, -0.04], [-0.09, 0.0, 0.0]])
def test_two_detectors_that_disagree_beyond_the_gate_do_not_rename_the_fruits(offset):
    # R10: each frame used to rename every fruit (the second detector's 6 cm beyond the 5 cm
    # gate), and a fruit given to an arm dropped out of its planner's ripe detections
    d, missing = _run_with_two_detectors(np.array(offset))
    assert len(d.picked) == len(ROW_OF_FOUR), (d.picked, d.assignments)
    assert sorted(d.picked) == [f'ripe_{k}' for k in range(len(ROW_OF_FOUR))]   # 4 names only
    assert not d.failures and not missing, (d.failures, missing[:5])
    assert len(d.assignments) == len(ROW_OF_FOUR)


def test_a_frame_that_matches_nothing_renames_nothing_and_says_so():
    d = Dispatcher(ARMS, SETTINGS, gate=0.05, timeout=5.0)
    d.observe(ROW_OF_FOUR[:1])
    # one fruit, off by 8 cm: nothing can tell a disagreeing detector from another fruit
    naming = d.observe(ROW_OF_FOUR[:1] + [0.08, 0.0, 0.0])
    assert naming.new == ['ripe_1'] and naming.known == 1
    assert 'matched none of the 1 fruits' in naming.warning(0.05)
    # ... and the first name is still there when its detector's frame comes again
    assert d.observe(ROW_OF_FOUR[:1]).names == ['ripe_0']
    assert d.observe(ROW_OF_FOUR[:1] + [0.08, 0.0, 0.0]).names == ['ripe_1']


def test_the_way_home_goes_down_first_and_keeps_within_the_joint_limits():
    kin = ARMS[LEFT].kinematics
    start = kin.inverse(np.array([[0.2, 0.25, 0.31]]))[0]
    times, positions = home_trajectory(kin, start)
    home = kin.inverse(np.asarray(kin.arm.home_position, dtype=float))[0]
    assert positions[-1] == pytest.approx(home)
    assert positions[0][0] == pytest.approx(home[0])                  # down first ...
    assert positions[0][1:] == pytest.approx(start[1:])               # ... the arm still
    assert kin.within_limits(positions).all()
    previous, t0 = start, 0.0
    for t, q in zip(times, positions):                                # cubic peaks in limits
        dq = np.abs(q - previous)
        assert (1.5 * dq / (t - t0) <= kin.velocity_max + 1e-12).all()
        assert (6.0 * dq / (t - t0) ** 2 <= kin.acceleration_max + 1e-12).all()
        previous, t0 = q, t


def test_each_arm_gets_its_own_controller_topics_and_a_parameter_file():
    left = ROBOT[LEFT]
    overrides = left.planner_overrides(CONFIG.robot_frame, PlannerNodeParams.default().action_name)
    assert overrides['action_name'] == '/left_arm/scara_arm_controller/follow_joint_trajectory'
    assert overrides['detection_translation'] == pytest.approx(-left.mount)
    tree = parameter_file({'frame_id': 'left_arm_base', 'arm.elbow': -1})
    assert tree == {'/**': {'ros__parameters': {'frame_id': 'left_arm_base',
                                                'arm': {'elbow': -1}}}}
    single = list(RecorderParams.default().topics)
    topics = robot_topics(ROBOT, single)
    assert {'/left_arm/pick_report', '/right_arm/pick_report', '/allocator_node/allocation',
            '/left_arm/planner_node/plan_report', '/right_arm/joint_states', 'fruits/ripe',
            '/left_arm/fruits/ripe', '/clock'} <= set(topics)
    assert '/harvester_sim_node/pick_report' not in topics and len(set(topics)) == len(topics)
    assert robot_topics(robot_arms(CONFIG.arms, PLANNER), single) == single


def test_the_messages_constants_are_the_allocations_words():
    from iprompt_msgs.msg import AllocationDecision, ArmActivity

    assert [REASONS.index(r) for r in REASONS] == [
        AllocationDecision.ASSIGNED, AllocationDecision.OUT_OF_REACH,
        AllocationDecision.TOO_CLOSE_TO_OTHER_ARM, AllocationDecision.FAILED_TOO_OFTEN,
        AllocationDecision.WAITING]
    assert ACTIVITIES == (ArmActivity.IDLE, ArmActivity.STARTING, ArmActivity.PICKING,
                          ArmActivity.HOMING)
