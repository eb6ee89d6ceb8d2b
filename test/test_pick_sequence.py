"""planner_node's picks one after another, without ROS.

Which pick may start (busy, refused, fresh detections after the cut), pick_all's count, where the
next pick starts, and the closed loop's check of a running pick, on real plans.
"""

import dataclasses

import numpy as np
import pytest

from iprompt_ros.behaviour.closed_loop import TARGET_MOVED, ClosedLoop
from iprompt_ros.behaviour.pick_sequence import PickSequence
from iprompt_ros.config.params import PlannerParams
from iprompt_ros.planning.planner import IProMPPlanner
from iprompt_ros.planning.scene import Scene

PARAMS = PlannerParams.default()
PLANNER = IProMPPlanner(PARAMS)
HOME = np.array(PARAMS.arm.home_position)
SCENE = Scene(ids=('ripe_0', 'unripe_0'), ripe=np.array([True, False]),
              positions=np.array([[0.0, 0.25, 0.30], [0.08, 0.25, 0.28]]),
              stem_roots=np.array([[0.0, 0.25, 0.4], [0.08, 0.25, 0.4]]),
              table_top_z=0.4, name='pick_sequence_test')
PLAN = PLANNER.plan(HOME, 'ripe_0', SCENE)
NO_RIPE = dataclasses.replace(SCENE, ripe=np.array([False, False]))


def ready() -> bool:
    return True


def test_an_idle_sequence_may_pick_on_any_detections():
    picks = PickSequence(HOME)
    assert picks.busy() is None and picks.fresh() and not picks.continues()
    assert picks.refusal(SCENE, ready, 'server') is None
    np.testing.assert_array_equal(picks.start, HOME)
    assert picks.start is not HOME                          # the caller's array stays its own


def test_busy_says_why_and_in_progress():
    picks = PickSequence(HOME)
    picks.preparing = True
    assert picks.busy() == ('a pick is in progress (waiting for the action server or fresh '
                            'detections)')
    picks.sent(PLAN)
    assert picks.busy() == 'a pick is in progress (ripe_0)'
    picks.picks_left = 2
    assert picks.busy() == 'pick_all is in progress: 2 pick(s) left'


def test_refusals_in_order_and_pick_all_stops_only_where_waiting_would_not_help():
    asked = []

    def not_ready() -> bool:
        asked.append(True)
        return False
    picks = PickSequence(HOME, picks_left=3)
    assert picks.refusal(None, not_ready, 'srv') == 'no detections yet' and picks.picks_left == 3
    picks.finished(True, now=10.0)                           # a cut: these detections are old
    picks.picks_left = 3
    assert picks.refusal(SCENE, not_ready, 'srv') == 'no detections newer than the last pick yet'
    assert picks.picks_left == 3 and not asked               # the server is asked last
    picks.detected(10.1, now=10.1)
    picks.detected(10.2, now=10.2)
    assert picks.refusal(SCENE, not_ready, 'srv') == 'action server srv is not available'
    assert picks.picks_left == 0 and asked == [True]
    picks.picks_left = 3
    assert picks.refusal(NO_RIPE, not_ready, 'srv') == 'no ripe fruit detected'
    assert picks.picks_left == 0
    picks.sent(PLAN)
    assert picks.refusal(SCENE, ready, 'srv') == 'a pick is in progress'


def test_no_ripe_fruit_sure_enough_names_the_unsure_ones():
    """A ripe fruit the tracker is unsure of is no target: the refusal says so, not 'none'."""
    unsure = dataclasses.replace(NO_RIPE, sigmas=np.array([0.0042, 0.001]))
    why = PickSequence(HOME).refusal(unsure, ready, 'srv', max_sigma=0.003)
    assert why.startswith('no ripe fruit detected sure enough to pick: 1 fruit(s) less sure '
                          'than 3.0 mm') and 'ripe_0 (4.2 mm)' in why, why
    assert PickSequence(HOME).refusal(NO_RIPE, ready, 'srv', 0.003) == 'no ripe fruit detected'


def test_after_a_pick_only_the_second_pair_stamped_after_its_end_is_fresh():
    picks = PickSequence(HOME)
    picks.sent(PLAN)
    picks.finished(True, now=10.0)
    assert not picks.fresh()
    picks.detected(10.5, now=10.5)  # the first pair after the end may still show the fruit
    assert not picks.fresh()
    picks.detected(10.6, now=10.6)
    assert picks.fresh()
    late = PickSequence(HOME)
    late.finished(False, now=10.0)
    late.detected(9.5, now=10.2)    # pairs stamped before the end, though they came after it
    late.detected(9.8, now=10.3)
    assert not late.fresh()
    late.detected(10.1, now=10.4)
    assert late.fresh()


def test_a_cut_taken_on_another_clock_is_taken_again_on_the_detections_clock():
    """Red team, round four (R4): use_sim_time off during a pick, then on again.

    The pick's end was stamped on the wall clock (1.8e9 s), and no detection stamped on the
    simulation's clock was ever fresh again: every pick refused until the node restarted.
    """
    wall, sim = 1.8e9, 1000.0
    picks = PickSequence(HOME)
    picks.detected(sim, now=sim)
    picks.sent(PLAN)
    picks.finished(True, now=wall)
    picks.detected(sim + 0.1, now=sim + 0.1)    # back on the simulation's clock
    assert not picks.fresh() and picks.cut_stamp == sim + 0.1
    picks.detected(sim + 0.2, now=sim + 0.2)
    assert picks.fresh()
    # a simulation restarted at zero: the pick ended at 500 s of the clock before
    restarted = PickSequence(HOME)
    restarted.finished(True, now=500.0)
    restarted.detected(0.1, now=0.1)
    assert not restarted.fresh()                # the first pair after the pick, as ever
    restarted.detected(0.2, now=0.2)
    assert restarted.fresh()
    # on one clock nothing changes: late pairs stamped before the end stay stale
    late = PickSequence(HOME)
    late.finished(True, now=10.0)
    late.detected(9.8, now=10.1)
    late.detected(9.9, now=10.2)
    assert not late.fresh() and late.cut_stamp == 10.0


def test_pick_all_counts_down_and_goes_on_only_when_free_and_fresh():
    picks = PickSequence(HOME, picks_left=2)
    assert picks.continues()
    picks.began(None)
    picks.sent(PLAN)
    assert picks.picks_left == 1 and picks.loop is None
    picks.finished(True, now=1.0)
    assert picks.plan is None and not picks.continues()    # waits for fresh detections
    picks.detected(1.1, now=1.1)
    picks.detected(1.2, now=1.2)
    assert picks.continues()
    picks.preparing = True
    assert not picks.continues()
    picks.preparing = False
    picks.began(None)
    picks.began(None)
    assert picks.picks_left == 0                            # never below zero


def test_a_successful_pick_starts_the_next_at_its_target_a_failed_one_stops_pick_all():
    picks = PickSequence(HOME, picks_left=2)
    picks.sent(PLAN)
    picks.accepted(3.0)
    picks.finished(True, now=5.0)
    np.testing.assert_array_equal(picks.start, PLAN.target)
    assert picks.start is not PLAN.target
    assert (picks.plan, picks.loop, picks.goal_start, picks.cut_stamp) == (None, None, None, 5.0)
    assert picks.picks_left == 2
    picks.sent(PLAN)
    picks.finished(False, now=6.0)
    assert picks.picks_left == 0 and picks.cut_stamp == 6.0
    np.testing.assert_array_equal(picks.start, PLAN.target)


def moved(scene: Scene, fruit_id: str, offset) -> Scene:
    positions = scene.positions.copy()
    positions[scene.index(fruit_id)] += offset
    return dataclasses.replace(scene, positions=positions)


def running(max_replans: int = 3, match_distance: float = PARAMS.closed_loop.match_distance
            ) -> PickSequence:
    params = dataclasses.replace(PARAMS.closed_loop, enabled=True, max_replans=max_replans,
                                 match_distance=match_distance)
    picks = PickSequence(HOME)
    picks.began(ClosedLoop(PLANNER, PLAN, SCENE, params))
    picks.sent(PLAN)
    return picks


def test_the_closed_loop_waits_for_the_goal_and_the_arm():
    asked = []

    def position():
        asked.append(True)
        return HOME
    drifted = moved(SCENE, 'ripe_0', [0.02, 0.0, 0.0])
    assert PickSequence(HOME).follow(0.0, drifted, position) is None     # no closed loop
    picks = running()
    assert picks.follow(100.0, drifted, position) is None                # no goal accepted yet
    assert not asked
    picks.accepted(100.0)
    assert picks.follow(100.0, drifted, lambda: None) is None            # no joint_states yet
    assert picks.loop.replans == []


def test_the_closed_loop_re_plans_a_moved_target_from_the_goal_start():
    picks = running()
    picks.accepted(100.0)
    assert picks.follow(100.0, SCENE, lambda: HOME) is None              # checked: still holds
    assert picks.loop.next_check == pytest.approx(PARAMS.closed_loop.period)
    drifted = moved(SCENE, 'ripe_0', [0.02, 0.0, 0.0])
    early = 100.0 + 0.5 * PARAMS.closed_loop.period
    assert picks.follow(early, drifted, lambda: HOME) is None            # not due yet
    attempt = picks.follow(100.0 + PARAMS.closed_loop.period, drifted, lambda: HOME)
    assert attempt is not None and attempt.plan is not None
    assert attempt.trigger.reason == TARGET_MOVED
    assert attempt.elapsed == pytest.approx(PARAMS.closed_loop.period)
    np.testing.assert_allclose(attempt.plan.target, drifted.fruit('ripe_0').position)
    assert picks.loop.plan is attempt.plan and picks.loop.replans == [attempt]


def test_the_closed_loop_follows_fruits_by_position_not_by_name():
    # A detector numbers its fruits in the order it sees them: here the unripe fruit came back as
    # unripe_1 and a new one, nearer the row's start, took unripe_0 (it was ripe_0's neighbour
    # 8 cm away before). Matched by name, "unripe_0" would have jumped 10 cm.
    picks = running()
    picks.accepted(0.0)
    new_fruit = [-0.02, 0.25, 0.28]
    detected = Scene(ids=('ripe_0', 'unripe_0', 'unripe_1'), ripe=np.array([True, False, False]),
                     positions=np.array([[0.02, 0.25, 0.30], new_fruit, [0.08, 0.25, 0.28]]),
                     stem_roots=np.array([[0.02, 0.25, 0.4], [-0.02, 0.25, 0.4],
                                          [0.08, 0.25, 0.4]]),
                     table_top_z=0.4, name='pick_sequence_test')
    attempt = picks.follow(0.0, detected, lambda: HOME)
    assert attempt is not None and attempt.trigger.reason == TARGET_MOVED
    assert attempt.trigger.fruit_id == 'ripe_0'
    assert attempt.trigger.distance == pytest.approx(0.02)
    # the fruits keep the plan's names; the new one takes a name the plan never gave
    seen = picks.loop.seen
    assert seen.fruit('unripe_0').position.tolist() == [0.08, 0.25, 0.28]
    new_name, = set(seen.ids) - set(SCENE.ids)
    np.testing.assert_array_equal(seen.fruit(new_name).position, new_fruit)
    np.testing.assert_array_equal(seen.fruit('ripe_0').stem_root, SCENE.fruit('ripe_0').stem_root)
    np.testing.assert_allclose(attempt.plan.target, [0.02, 0.25, 0.30])


def test_a_failed_re_plan_is_handed_back_with_its_error():
    # 0.445 m from the base, past the arm's 0.44 m reach; a wide gate still matches the target
    picks = running(max_replans=1, match_distance=0.2)
    picks.accepted(0.0)
    attempt = picks.follow(0.0, moved(SCENE, 'ripe_0', [0.0, 0.195, 0.0]), lambda: HOME)
    assert attempt is not None and attempt.plan is None and 'WorkspaceError' in attempt.error
    assert picks.loop.plan is PLAN
    assert picks.follow(10.0, moved(SCENE, 'ripe_0', [0.02, 0.0, 0.0]), lambda: HOME) is None


def test_a_re_plan_the_controller_refuses_leaves_the_running_plan_in_charge():
    """A refused re-plan ended the pick while the old goal went on and cut the fruit."""
    picks = running()
    picks.accepted(1.0)
    picks.follow(1.0, SCENE, lambda: HOME)
    drifted = moved(SCENE, 'ripe_0', [0.02, 0.0, 0.0])
    attempt = picks.follow(1.0 + PARAMS.closed_loop.period, drifted, lambda: HOME)
    assert attempt is not None and attempt.plan is not None
    assert attempt.trigger.reason == TARGET_MOVED
    running_plan = PLAN                                     # what running() sent
    picks.sent(attempt.plan)
    assert picks.plan is attempt.plan and picks.goal_start is None
    picks.refused('the controller rejected the re-plan\'s goal')
    # the running goal's plan and start again, and the attempt kept as a failed one
    assert picks.plan is running_plan and picks.goal_start == 1.0
    assert picks.loop.plan is running_plan and picks.loop.replanned == 0
    assert picks.loop.replans[-1].error == 'the controller rejected the re-plan\'s goal'
    # ... and a refusal with no re-plan under way changes nothing
    picks.refused('again')
    assert picks.plan is running_plan and picks.goal_start == 1.0


def test_a_target_missing_from_a_frame_keeps_its_name_and_a_misnamed_neighbour_does_not_take_it():
    """A frame without the target hands its name to no other fruit.

    Red team, round three: after such a frame an unripe neighbour the detector called ripe took
    the name ``ripe_0``, and the pick was re-planned towards it (82.5 mm).
    """
    loop = ClosedLoop(PLANNER, PLAN, SCENE, dataclasses.replace(PARAMS.closed_loop, enabled=True))
    neighbour = SCENE.positions[1]
    # one frame: the target hidden (by the funnel), the neighbour called ripe, so named ripe_0
    hidden = Scene(ids=('ripe_0',), ripe=np.array([True]), positions=neighbour[None],
                   stem_roots=SCENE.stem_roots[1:], table_top_z=SCENE.table_top_z)
    named = loop.track(hidden)
    assert named.ids == ('unripe_0',) and not named.ripe[0]
    # the next frame: both again, the detector's names swapped by its order
    both = Scene(ids=('ripe_0', 'ripe_1'), ripe=np.array([True, True]),
                 positions=SCENE.positions[::-1].copy(), stem_roots=SCENE.stem_roots[::-1].copy(),
                 table_top_z=SCENE.table_top_z)
    named = loop.track(both)
    assert dict(zip(named.ids, named.ripe.tolist())) == {'unripe_0': False, 'ripe_0': True}
    np.testing.assert_allclose(named.fruit('ripe_0').position, SCENE.fruit('ripe_0').position)
