"""The closed loop: when the rest of a plan no longer holds, the bound on re-plans.

The tests also cover the rest of MP2 re-planned from the arm's position, a preempting trajectory,
and closed-loop picks in the simulation.
"""

import csv
import dataclasses

import numpy as np
import pytest

from iprompt_ros.behaviour import closed_loop
from iprompt_ros.behaviour.closed_loop import (IN_THE_WAY, PUSH_MOVED, TARGET_MOVED, ClosedLoop,
                                               check, detected_scene, tracked)
from iprompt_ros.config.params import PlannerParams
from iprompt_ros.config.resources import config_path
from iprompt_ros.errors import ParameterError, WorkspaceError
from iprompt_ros.evaluation import (ALL_MODES, CLOSED_LOOP, MODES, ShuffledDetections,
                                    evaluate_pick, named_by_order, run_closed_loop)
from iprompt_ros.planning.clusters import occluded_cluster, split_seeds
from iprompt_ros.planning.planner import IProMPPlanner
from iprompt_ros.planning.scene import Scene
from iprompt_ros.sim.controller import JointTrajectory
from iprompt_ros.sim.harvester import APPROACH, Harvester

from helpers.optional import require

require('hypothesis')
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

# Pushes only (no passage), so that the plan pushes the fruit under the target.
PARAMS = PlannerParams.default().replace(**{'sip.passages': False})
PLANNER = IProMPPlanner(PARAMS)
LOOP, GRIPPER = PARAMS.closed_loop, PARAMS.gripper
HOME = np.array(PARAMS.arm.home_position)
# 'low' hangs in the funnel's way under the target, 'aside' 8 cm along the row, out of it.
SCENE = Scene(ids=('target', 'low', 'aside'), ripe=np.array([True, False, False]),
              positions=np.array([[0.0, 0.25, 0.30], [0.005, 0.25, 0.26], [0.08, 0.25, 0.28]]),
              stem_roots=np.array([[0.0, 0.25, 0.4], [0.005, 0.25, 0.4], [0.08, 0.25, 0.4]]),
              table_top_z=0.4, name='closed_loop_test')
PLAN = PLANNER.plan(HOME, 'target', SCENE)
TIMES = dict(zip(PLAN.via_kinds, PLAN.via_times))


def moved(scene, fruit_id, offset):
    positions = scene.positions.copy()
    positions[scene.index(fruit_id)] += offset
    return dataclasses.replace(scene, positions=positions)


def on_path(t):
    return PLAN.positions[np.searchsorted(PLAN.times, t)]


def test_the_plan_pushes_the_fruit_in_the_way():
    assert [p.fruit_id for p in PLAN.pushes] == ['low']
    assert TIMES['approach'] < TIMES['contact:low'] < TIMES['release:low'] < TIMES['target']


def test_a_still_scene_never_triggers():
    pushed = moved(SCENE, 'low', PLAN.pushes[0].pushed_position - SCENE.fruit('low').position)
    for t in np.linspace(0.0, PLAN.duration, 60):
        assert check(PLAN, t, on_path(t), SCENE, SCENE, LOOP, GRIPPER) is None, t
        if t >= TIMES['release:low']:      # where the push left it
            assert check(PLAN, t, on_path(t), pushed, SCENE, LOOP, GRIPPER) is None, t


def test_a_fruit_knocked_into_the_way_triggers():
    t = TIMES['approach']
    # 'aside' swung under the target, above the arm: the rising funnel would swallow it.
    knocked = moved(SCENE, 'aside', [-0.075, 0.0, -0.005])
    trigger = check(PLAN, t, on_path(t), knocked, SCENE, LOOP, GRIPPER)
    assert trigger is not None and (trigger.reason, trigger.fruit_id) == (IN_THE_WAY, 'aside')
    assert trigger.distance == pytest.approx(np.hypot(0.075, 0.005))
    # Swung the same way but still clear of the funnel: nothing to do.
    nudged = moved(SCENE, 'aside', [0.02, 0.0, 0.0])
    assert check(PLAN, t, on_path(t), nudged, SCENE, LOOP, GRIPPER) is None
    # Once the opening is above it, a fruit in the column is no longer in the way.
    assert check(PLAN, t, [0.0, 0.25, 0.285], knocked, SCENE, LOOP, GRIPPER) is None


def test_a_pushed_fruit_back_in_the_way_triggers():
    t = TIMES['release:low'] + 0.01
    lagging = on_path(t) - [0.0, 0.0, 0.02]           # the arm 2 cm under the fruit, rising
    trigger = check(PLAN, t, lagging, SCENE, SCENE, LOOP, GRIPPER)   # 'low' swung back to its rest
    assert trigger is not None and (trigger.reason, trigger.fruit_id) == (IN_THE_WAY, 'low')
    pushed = moved(SCENE, 'low', PLAN.pushes[0].pushed_position - SCENE.fruit('low').position)
    assert check(PLAN, t, lagging, pushed, SCENE, LOOP, GRIPPER) is None


def test_the_target_moved_triggers_until_it_is_entering():
    t = TIMES['approach']
    cases = (([0.005, 0.0, 0.0], True), ([0.0, 0.002, 0.0], False), ([0.0, 0.0, -0.01], True))
    for offset, due in cases:
        trigger = check(PLAN, t, on_path(t), moved(SCENE, 'target', offset), SCENE, LOOP, GRIPPER)
        assert (trigger is not None) == due, offset
        if due:
            assert (trigger.reason, trigger.fruit_id) == (TARGET_MOVED, 'target')
    # Within freeze_distance under the target it is entering the funnel and moves with it.
    entering = PLAN.target - [0.0, 0.0, 0.5 * LOOP.freeze_distance]
    knocked = moved(SCENE, 'target', [0.01, 0.0, 0.0])
    assert check(PLAN, TIMES['below_target'], entering, knocked, SCENE, LOOP, GRIPPER) is None


def test_an_unsure_estimate_moves_by_more_than_its_jitter_before_it_triggers():
    """Fused detections jitter: a move counts beyond tolerance + k sigma of the two estimates."""
    t = TIMES['approach']
    sigma = 0.0013                          # a target fused from 3 mm frames
    unsure = dataclasses.replace(SCENE, sigmas=np.full(len(SCENE), sigma))
    jitter = moved(unsure, 'target', [0.0035, 0.0, 0.0])
    assert check(PLAN, t, on_path(t), jitter, unsure, LOOP, GRIPPER) is None
    exact = dataclasses.replace(LOOP, uncertainty_sigmas=0.0)
    trigger = check(PLAN, t, on_path(t), jitter, unsure, exact, GRIPPER)
    assert trigger is not None and trigger.reason == TARGET_MOVED
    limit = LOOP.target_tolerance + LOOP.uncertainty_sigmas * np.hypot(sigma, sigma)
    knocked = moved(unsure, 'target', [limit + 0.001, 0.0, 0.0])
    trigger = check(PLAN, t, on_path(t), knocked, unsure, LOOP, GRIPPER)
    assert trigger is not None and trigger.distance == pytest.approx(limit + 0.001)
    # the truth (sigmas 0) is judged as before
    assert check(PLAN, t, on_path(t), moved(SCENE, 'target', [0.0035, 0.0, 0.0]), SCENE, LOOP,
                 GRIPPER) is not None


def test_a_fruit_still_to_push_that_moved_triggers_but_not_while_pushed():
    before = TIMES['approach']
    trigger = check(PLAN, before, on_path(before), moved(SCENE, 'low', [0.0, 0.015, 0.0]), SCENE,
                    LOOP, GRIPPER)
    assert trigger is not None and (trigger.reason, trigger.fruit_id) == (PUSH_MOVED, 'low')
    assert check(PLAN, before, on_path(before), moved(SCENE, 'low', [0.0, 0.005, 0.0]), SCENE,
                 LOOP, GRIPPER) is None
    during = 0.5 * (TIMES['contact:low'] + TIMES['release:low'])    # the rim carries it
    assert check(PLAN, during, on_path(during), moved(SCENE, 'low', [0.03, 0.0, 0.0]), SCENE, LOOP,
                 GRIPPER) is None


@pytest.mark.parametrize('bound', [0, 1, 2])
def test_the_bound_on_re_plans_holds(bound):
    loop = ClosedLoop(PLANNER, PLAN, SCENE, dataclasses.replace(LOOP, max_replans=bound))
    sent, elapsed = 0, 0.0
    for k in range(12):
        # The target keeps drifting 1 cm per detection: every check wants a re-plan.
        now = moved(SCENE, 'target', [0.01 * (k + 1), 0.0, 0.0])
        if loop.update(elapsed, HOME, now) is not None:
            sent, elapsed = sent + 1, 0.0
        elapsed += LOOP.period
    assert sent == loop.replanned == len(loop.replans) == bound
    assert all(r.trigger.reason == TARGET_MOVED for r in loop.replans)
    if bound:
        drifted = SCENE.fruit('target').position + [0.01 * bound, 0.0, 0.0]
        np.testing.assert_allclose(loop.plan.target, drifted)


def test_checks_come_once_per_period():
    loop = ClosedLoop(PLANNER, PLAN, SCENE, LOOP)
    assert loop.due(0.0)
    assert loop.update(0.0, HOME, SCENE) is None
    assert not loop.due(0.5 * LOOP.period) and loop.due(LOOP.period)


def test_a_failed_re_plan_counts_and_keeps_the_plan():
    loop = ClosedLoop(PLANNER, PLAN, SCENE, dataclasses.replace(LOOP, max_replans=1))
    # The target 'moved' out of the arm's reach: the re-plan fails, the running plan stays.
    assert loop.update(0.0, HOME, moved(SCENE, 'target', [0.0, 1.0, 0.0])) is None
    assert loop.plan is PLAN and loop.replanned == 0 and len(loop.replans) == 1
    assert 'WorkspaceError' in loop.replans[0].error
    assert not loop.due(1.0)


def test_the_rest_of_mp2_from_the_arms_position():
    kin = PLANNER.kinematics
    below_low = np.array([0.0, 0.25, 0.235])          # above p_bs, under 'low'
    rest = PLANNER.plan_rest(below_low, 'target', SCENE)
    assert rest.via_kinds[0] == 'start' and 'approach' not in rest.via_kinds
    assert rest.via_kinds[1:] == ('contact:low', 'release:low', 'below_target', 'target')
    np.testing.assert_allclose(rest.positions[0], below_low, atol=1e-4)
    np.testing.assert_allclose(rest.positions[-1], SCENE.fruit('target').position, atol=1e-4)
    assert rest.via_errors.max() < 1e-4 and len(rest.time_scales) == 1
    assert kin.within_limits(rest.joint_positions).all()
    assert np.all(np.abs(rest.joint_velocities) <= kin.velocity_max * (1 + 1e-9))
    assert np.all(np.abs(rest.joint_accelerations) <= kin.acceleration_max * (1 + 1e-9))
    # From above 'low' its stem still rises through the funnel's column: it would catch on the rim.
    above_low = np.array([0.0, 0.25, 0.28])
    assert [p.fruit_id for p in PLANNER.plan_rest(above_low, 'target', SCENE).pushes] == ['low']
    # A stem that leans out of the column under the opening: the funnel has risen past that fruit.
    roots = SCENE.stem_roots.copy()
    roots[1] = [0.005, 0.55, 0.4]
    leaning = dataclasses.replace(SCENE, stem_roots=roots)
    assert [p.fruit_id for p in PLANNER.plan_rest(below_low, 'target', leaning).pushes] == ['low']
    assert PLANNER.plan_rest(above_low, 'target', leaning).pushes == ()
    with pytest.raises(WorkspaceError, match='nothing is left to re-plan'):
        PLANNER.plan_rest([0.0, 0.25, 0.29], 'target', SCENE)


def test_replan_rest_above_p_bs_and_fresh_below():
    above = closed_loop.replan(PLANNER, 'target', np.array([0.0, 0.25, 0.235]), SCENE)
    assert 'approach' not in above.via_kinds
    below = closed_loop.replan(PLANNER, 'target', HOME, SCENE)
    assert below.via_kinds[:2] == ('start', 'approach')
    fresh = closed_loop.replan(PLANNER, 'target', np.array([0.0, 0.25, 0.235]), SCENE,
                               dataclasses.replace(LOOP, replan='fresh'))
    assert fresh.via_kinds[:2] == ('start', 'approach')


def test_detected_scene_keeps_the_roots_and_drops_cut_fruits():
    positions = SCENE.positions + [0.001, 0.0, 0.0]
    positions[1] = np.nan
    now = detected_scene(SCENE, positions)
    assert now.ids == ('target', 'aside')
    np.testing.assert_allclose(now.positions, positions[[0, 2]])
    np.testing.assert_allclose(now.stem_roots, SCENE.stem_roots[[0, 2]])


def as_detected(scene, order, offsets=0.0):
    """``scene``'s fruits ``order`` moved by ``offsets``, named as planner_node's detections."""
    return named_by_order(scene, scene.positions + offsets, order)


@settings(max_examples=40, deadline=None)
@given(seed=st.sampled_from(split_seeds('tuning', 30)), data=st.data())
def test_tracking_names_each_fruit_as_before_whatever_the_order(seed, data):
    scene = occluded_cluster(seed)
    order = data.draw(st.permutations(range(len(scene))))
    hidden = data.draw(st.sets(st.sampled_from(order), max_size=len(scene) - 1))
    order = [i for i in order if i not in hidden]
    # up to 3 mm of detection noise per axis: well within the gate and the gaps between fruits
    offsets = data.draw(st.lists(st.tuples(*[st.floats(-0.003, 0.003)] * 3),
                                 min_size=len(order), max_size=len(order)))
    moved_by = np.zeros((len(scene), 3))
    moved_by[order] = np.array(offsets).reshape(-1, 3)
    now = tracked(scene, as_detected(scene, order, moved_by), LOOP.match_distance)
    assert now.ids == tuple(scene.ids[i] for i in order)
    np.testing.assert_array_equal(now.stem_roots, scene.stem_roots[order])
    np.testing.assert_array_equal(now.ripe, scene.ripe[order])


def test_a_new_order_triggers_nothing_once_tracked():
    # The node's names: planned on detections in one order, checked on the same fruits in another.
    planned = as_detected(SCENE, [0, 1, 2], np.zeros((3, 3)))
    plan = PLANNER.plan(HOME, 'ripe_0', planned)
    other_order = as_detected(SCENE, [0, 2, 1], np.zeros((3, 3)))   # low and aside swap names
    t = TIMES['approach']
    raw = check(plan, t, on_path(t), other_order, planned, LOOP, GRIPPER)
    assert raw is not None and raw.reason == PUSH_MOVED             # by name, 'low' moved 8 cm
    assert check(plan, t, on_path(t), tracked(planned, other_order, LOOP.match_distance),
                 planned, LOOP, GRIPPER) is None


def test_a_new_fruit_never_takes_a_name_the_plan_knows():
    # The target hidden, a new unripe fruit appears: the detector calls it unripe_1, which is the
    # name the plan gave 'aside'; 'aside' itself moved past the gate.
    planned = as_detected(SCENE, [0, 1, 2], np.zeros((3, 3)))
    positions = np.array([[0.005, 0.25, 0.26], [-0.08, 0.25, 0.28], [0.13, 0.25, 0.28]])
    detected = Scene(ids=('unripe_0', 'unripe_1', 'unripe_2'), ripe=np.zeros(3, dtype=bool),
                     positions=positions, stem_roots=positions * [1, 1, 0] + [0, 0, 0.4],
                     table_top_z=0.4)
    now = tracked(planned, detected, LOOP.match_distance)
    assert now.ids[0] == 'unripe_0'                                  # low, still where it was
    assert 'ripe_0' not in now and not set(now.ids[1:]) & set(planned.ids)
    assert len(set(now.ids)) == 3
    loop = ClosedLoop(PLANNER, PLANNER.plan(HOME, 'ripe_0', planned), planned, LOOP)
    assert loop.track(detected).ids == now.ids and loop.seen is not None
    # the next detections are matched against these, so the new fruit keeps its new name
    assert loop.track(detected).ids == now.ids


def test_parameters_are_declared_with_ranges():
    loop = PlannerParams.default().closed_loop
    assert loop.enabled is False and 1 <= loop.max_replans <= 10
    for name, value in (('closed_loop.max_replans', 11), ('closed_loop.max_replans', 1.5),
                        ('closed_loop.period', 0.0), ('closed_loop.replan', 'again')):
        with pytest.raises(ParameterError, match='closed_loop'):
            PARAMS.replace(**{name: value})


# -- in the simulation
# ------------------------------------------------------------------------------
@pytest.fixture(scope='module')
def harvester():
    with Harvester(planner=PARAMS) as h:
        yield h


def test_preempt_starts_from_the_arms_state_and_keeps_the_pick(harvester):
    with pytest.raises(RuntimeError, match='no pick'):
        harvester.preempt(JointTrajectory.from_path(PLAN))
    harvester.load_scene(SCENE)
    harvester.reset(PLANNER.kinematics.inverse(HOME)[0])
    harvester.start_pick(JointTrajectory.from_path(PLAN), 'target')
    for _ in range(120):
        harvester.step()
    q, qd = harvester.world.joint_state()
    assert np.abs(qd).max() > 0.01                     # moving
    rest = PLANNER.plan(PLANNER.kinematics.forward(q)[0], 'target', SCENE)
    harvester.preempt(JointTrajectory(*closed_loop.preempting_samples(rest)))
    reference = harvester.controller.trajectory.sample(np.array([0.0]))
    np.testing.assert_allclose(reference[0][0], q, atol=1e-12)
    np.testing.assert_allclose(reference[1][0], qd, atol=1e-12)
    assert harvester.phase == APPROACH and harvester._pick.target == 'target'
    while harvester.busy:
        harvester.step()
    assert harvester.result.success and harvester.result.start_time == 0.0


def test_modes_keep_the_default_three():
    assert MODES == ('iprompt', 'no_push', 'vertical') and ALL_MODES == MODES + (CLOSED_LOOP,)


def test_a_still_pick_in_closed_loop_is_not_re_planned(harvester):
    scene = Scene.from_yaml(config_path('scenes', 'c_iv.yaml'))
    evaluation = evaluate_pick(harvester, IProMPPlanner(), scene, 'target', CLOSED_LOOP)
    assert evaluation.mode == CLOSED_LOOP and evaluation.clean, evaluation.result
    assert evaluation.replans == 0 and evaluation.replan_reasons == ()


def stale_target(name):
    """Bundled scene ``name`` and detections of it with the target, stem and all, 2 cm off in x."""
    truth = Scene.from_yaml(config_path('scenes', f'{name}.yaml'))
    shift = np.array([0.02, 0.0, 0.0])
    roots = truth.stem_roots.copy()
    roots[truth.index('target')] += shift
    return truth, dataclasses.replace(moved(truth, 'target', shift), stem_roots=roots)


@pytest.mark.parametrize('name', ['c_iv', 'fig7b'])
def test_a_stale_target_detection_is_corrected_in_closed_loop(harvester, name):
    # The plan is made from detections that put the target 2 cm off; the world holds it where it
    # is.
    truth, stale = stale_target(name)
    planner = IProMPPlanner()
    opened = evaluate_pick(harvester, planner, truth, 'target', 'iprompt', detected=stale)
    assert not opened.result.success and opened.replans == 0     # aims 2 cm off and misses
    closed = evaluate_pick(harvester, planner, truth, 'target', CLOSED_LOOP, detected=stale)
    assert closed.clean, closed.result
    assert closed.replans == 1
    assert 'target_moved:target (20.0 mm)' in closed.replan_reasons[0]
    # The re-plan, from the world's detections, rose under the target's true position.
    assert closed.table['target'].d_min < 0.01


def test_run_closed_loop_aims_at_the_detected_target(harvester):
    truth = Scene.from_yaml(config_path('scenes', 'c_iv.yaml'))
    stale = moved(truth, 'target', [0.0, 0.02, 0.0])
    planner = IProMPPlanner()
    start = np.array(planner.params.arm.home_position)
    harvester.load_scene(truth)
    harvester.reset(planner.kinematics.inverse(start)[0])
    plan = planner.plan(start, 'target', stale)
    result, loop = run_closed_loop(harvester, planner, plan, stale, 'target')
    assert result.success and loop.replanned == 1
    np.testing.assert_allclose(loop.plan.target, truth.fruit('target').position, atol=1e-3)


@pytest.mark.parametrize('name', ['c_iv', 'fig7b'])
def test_the_closed_loop_tracks_detections_that_come_in_any_order(harvester, name):
    # test_a_stale_target_detection_is_corrected_in_closed_loop with the fruits named as a
    # detector names them, in a new order at every check: the loop tracks them by position.
    truth, stale = stale_target(name)
    detector = ShuffledDetections(seed=7)
    planner = IProMPPlanner()
    start = np.array(planner.params.arm.home_position)
    harvester.load_scene(truth)
    harvester.reset(planner.kinematics.inverse(start)[0])
    plan = planner.plan(start, 'target', stale)
    result, loop = run_closed_loop(harvester, planner, plan, stale, 'target', detector)
    assert len(detector.orders) > 5 and any(list(o) != sorted(o) for o in detector.orders)
    assert result.success and loop.replanned == 1, (result, loop.replans)
    assert loop.replans[0].trigger.reason == TARGET_MOVED
    assert loop.replans[0].trigger.fruit_id == 'target'
    np.testing.assert_allclose(loop.plan.target, truth.fruit('target').position, atol=1e-3)


def test_iprompt_evaluate_runs_the_closed_loop_in_process(tmp_path):
    # over ROS too: test_evaluate_agreement runs the mode both ways
    from iprompt_ros.cli import evaluate

    args = ['--clusters', 'held_out:2', '--scenes', '', '--modes', 'iprompt,iprompt_closed',
            '--no-progress', '--in-process', '--output', str(tmp_path)]
    assert evaluate.main(args) == 0
    with (tmp_path / 'results.csv').open(newline='') as stream:
        rows = list(csv.DictReader(stream))
    assert sorted(r['mode'] for r in rows) == ['iprompt', 'iprompt', CLOSED_LOOP, CLOSED_LOOP]
    assert all(r['replans'] == '0' for r in rows)     # the world's true detections: nothing moved


def test_planner_node_re_plans_a_pick_over_ros(tmp_path):
    # Over DDS: the simulation's detections carry 2 mm of noise, so the target seems to move by
    # more than closed_loop.target_tolerance while the pick runs. planner_node re-plans from the
    # arm's joint_states, preempts its own goal, and the simulation carries the pick on: one pick,
    # cut, and plan reports numbered by re-plan with their reason.
    from iprompt_ros.graph import harness
    from iprompt_ros.testing.system import System

    with harness(tmp_path) as h:
        system = System(h, scene='c_iv', sim_parameters={'detection_noise': 0.002},
                        planner_parameters={'closed_loop.enabled': True,
                                            'plan_on_detections': False,
                                            'detections_reliability': 'reliable'},
                        takes_turns=True)
        started = False
        for _ in range(150):                       # until the planner has detections and the arm
            answer = system.pick_next()
            if answer.success:
                started = True
                break
            system.wait_frames(1)
        assert started, answer
        assert system.wait_for_picks(1, 60.0), (system.pick_reports, system.planner.tail(40))
        system.wait_frames(5)
        picks, plans = system.pick_reports, system.plan_reports
        assert len(picks) == 1 and picks[0].outcome == 'cut', picks
        replans = [p for p in plans if p.replan > 0]
        assert replans, [(p.replan, p.replan_reason) for p in plans]
        assert [p.replan for p in replans] == list(range(1, len(replans) + 1))
        assert len(replans) <= PARAMS.closed_loop.max_replans
        assert all(p.replan_reason.startswith(('target_moved', 'push_moved', 'in_the_way'))
                   for p in replans)
        assert plans[0].replan == 0
        # every re-plan started from the arm's state (joint_states' velocities) and the controller
        # took it: a refused re-plan leaves the old goal running, which this test alone would pass
        log = system.planner.text()
        assert "rejected the re-plan's goal" not in log, system.planner.tail(40)
        assert log.count('re-planned (') == len(replans), system.planner.tail(40)
