"""SIP on every bundled scene, and its geometry as properties over random clusters.

The first part pins Algorithm 1 as the paper prints it (``sip.strategy: paper``); the second the
geometric strategy, the default (pushes and passages from the funnel's swept volume).
"""

import dataclasses
import math

import numpy as np
import pytest

from iprompt_ros.config.params import PlannerParams
from iprompt_ros.config.resources import config_path
from iprompt_ros.errors import TargetError
from iprompt_ros.planning.clusters import random_cluster
from iprompt_ros.planning.scene import Scene
from iprompt_ros.planning.sip import occlusion_margins, plan_pushes, pushed_pose, stem_occludes

from helpers.optional import require

require('hypothesis')
from hypothesis import example, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

PARAMS = PlannerParams.default().replace(**{'sip.strategy': 'paper'})
GEOMETRIC = PlannerParams.default()
R_G, R_F = PARAMS.gripper.opening_radius, PARAMS.gripper.fruit_radius_max
# the paper's unit vectors i, j
I, J = np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])  # noqa: E741

# scene -> pushes in order (fruit, direction name, u_p) and the other decisions (fruit -> action)
EXPECTED = {
    'c_i_above': ([('n1', 'v1', I)], {}),
    'c_i_below': ([], {}),
    'c_i_level': ([], {}),
    'c_ii_above': ([('n2', 'v1', -I)], {'n1': 'clear'}),
    'c_ii_below': ([], {}),
    'c_ii_level': ([], {}),
    'c_iii': ([], {}),
    'c_iv': ([('n1', 'v1', I)], {}),
    'c_vi': ([('n2', 'v2', J)], {'n1': 'dropped'}),
    'fig7a': ([('n1', 'v1', -I)], {}),
    'fig7b': ([('n2', 'v1', I), ('n1', 'v1', -I)], {}),
    'fig7c': ([('n_below', 'v1', -I)], {}),
}


def run(name, target='target', sip=None):
    scene = Scene.from_yaml(config_path('scenes', f'{name}.yaml'))
    return scene, plan_pushes(scene, target, PARAMS.gripper, sip or PARAMS.sip)


@pytest.mark.parametrize('name', sorted(EXPECTED))
def test_bundled_scene_decisions(name):
    pushes, others = EXPECTED[name]
    scene, result = run(name)
    assert [(p.fruit_id, p.direction_name) for p in result.pushes] == [
        (f, d) for f, d, _ in pushes
    ]
    for push, (_, _, direction) in zip(result.pushes, pushes):
        np.testing.assert_array_equal(push.direction, direction)
    actions = {d.fruit_id: d.action for d in result.decisions if d.action != 'push'}
    assert actions == others
    # Every bottom-subset fruit is below the target and in the gripper's column, lowest first.
    target = scene.fruit('target').position
    heights = [scene.fruit(f).position[2] for f in result.bottom]
    assert heights == sorted(heights)
    for fruit_id in result.bottom:
        offset = scene.fruit(fruit_id).position - target
        assert offset[2] < -PARAMS.sip.level_tolerance and abs(offset[0]) <= R_G
    assert set(result.selected) <= set(result.bottom)
    assert set(result.bottom) | set(result.plane) | set(result.top) <= set(result.cluster)


def test_subsets_are_reported():
    _, above = run('fig7c')
    assert above.top == ('n_above',) and above.bottom == ('n_below',)
    _, level = run('c_i_level')
    assert level.plane == ('n2',) and not level.bottom


def test_no_push_when_already_clear():
    scene, result = run('c_ii_above')
    clear = next(d for d in result.decisions if d.fruit_id == 'n1')
    fruit = scene.fruit('n1')
    theta = math.asin(R_G / fruit.stem_length)
    # d_theta <= 0 (leaning along u_p = +i, away from the target)
    assert clear.theta_0 >= theta
    assert (fruit.position - fruit.stem_root)[0] > 0
    assert 'n1' not in [p.fruit_id for p in result.pushes]


def test_pushing_off_plans_no_push_but_reports():
    _, result = run('fig7b', sip=dataclasses.replace(PARAMS.sip, pushing=False))
    assert result.pushes == ()
    assert {d.action for d in result.decisions} == {'off'}
    assert result.bottom == ('n2', 'n1')


def test_paper_unsigned_inclination_is_a_parameter():
    signed = run('c_ii_above')[1].pushes[0]
    unsigned = run('c_ii_above', sip=dataclasses.replace(PARAMS.sip, signed_inclination=False))[
        1
    ].pushes[0]
    # n2 leans towards the target: pushed through the vertical
    assert signed.lean < 0
    assert unsigned.d_theta == pytest.approx(signed.theta - signed.theta_0)
    assert (
        signed.d_theta == pytest.approx(signed.theta + signed.theta_0)
        and signed.d_theta > unsigned.d_theta
    )


def test_c_vi_keeps_the_straight_stem():
    scene, result = run('c_vi')
    target = scene.fruit('target').position
    for fruit_id in ('n1', 'n2'):
        fruit = scene.fruit(fruit_id)
        assert stem_occludes(target, fruit.position, fruit.stem_root, R_G)
    assert result.selected == ('n2',)
    kept = next(d for d in result.decisions if d.fruit_id == 'n2')
    dropped = next(d for d in result.decisions if d.fruit_id == 'n1')
    assert kept.theta_0 < dropped.theta_0


def test_stem_occlusion_geometry():
    target = np.array([0.0, 0.0, 0.3])
    assert stem_occludes(target, np.array([0.02, 0.0, 0.25]), np.array([0.02, 0.0, 0.4]), 0.03)
    assert not stem_occludes(target, np.array([0.04, 0.0, 0.25]), np.array([0.04, 0.0, 0.4]), 0.03)
    # leaning across the target's column, from outside it
    assert stem_occludes(target, np.array([0.05, 0.0, 0.25]), np.array([-0.05, 0.0, 0.4]), 0.03)
    # leaning away: only its part above the target would be close, and that part does not count
    assert not stem_occludes(target, np.array([0.045, 0.0, 0.25]), np.array([0.0, 0.0, 0.4]), 0.03)


@pytest.mark.parametrize('target, message', [('nope', 'not in the scene'), ('n1', 'not ripe')])
def test_bad_target(target, message):
    scene = Scene.from_yaml(config_path('scenes', 'c_iv.yaml'))
    with pytest.raises(TargetError, match=message):
        plan_pushes(scene, target, PARAMS.gripper, PARAMS.sip)


def check_push_geometry(scene, result):
    target = result.target_position
    for push in result.pushes:
        fruit = scene.fruit(push.fruit_id)
        length = fruit.stem_length
        assert push.d_theta > 0
        assert push.theta == pytest.approx(math.asin(min(1.0, R_G / length)))
        assert abs(push.lean) == pytest.approx(push.theta_0)
        assert push.d_theta == pytest.approx(push.theta - push.lean)       # sip.signed_inclination
        # lean > 0: the fruit already hangs out along u_p from below its root
        assert (
            np.sign(push.lean) == np.sign((fruit.position - push.root) @ push.direction)
            or push.lean == 0
        )
        # the pushed pose is on the stem's arc, d_theta away from the current pose
        assert np.linalg.norm(push.pushed_position - push.root) == pytest.approx(length, abs=1e-12)
        before, after = fruit.position - push.root, push.pushed_position - push.root
        angle = math.acos(np.clip(before @ after / (length * length), -1, 1))
        assert angle == pytest.approx(push.d_theta, abs=1e-7)
        # the chord of that arc is the displacement s
        assert np.linalg.norm(push.pushed_position - fruit.position) == pytest.approx(
            push.displacement
        )
        assert push.displacement == pytest.approx(
            math.sqrt(2 * length**2 * (1 - math.cos(push.d_theta)))
        )
        # the fruit moves along u_p (and rises, swinging on its stem)
        assert (push.pushed_position - fruit.position) @ push.direction > 0
        assert push.direction[2] == 0 and np.linalg.norm(push.direction) == pytest.approx(1.0)
        if push.direction_name == 'v1':
            assert np.sign(push.direction[0]) == (1 if fruit.position[0] >= target[0] else -1)
        else:
            np.testing.assert_array_equal(push.direction, J)
        # via-points: the gripper frame r_g + r_f behind the fruit along u_p (less the rim's
        # overlap after)
        np.testing.assert_allclose(
            push.contact_point, fruit.position - (R_G + R_F) * push.direction
        )
        np.testing.assert_allclose(push.release_point, push.pushed_position
                                   - (R_G + R_F - PARAMS.sip.push_overlap) * push.direction)


@pytest.mark.parametrize('name', sorted(EXPECTED))
def test_push_geometry_on_bundled_scenes(name):
    check_push_geometry(*run(name))


@settings(max_examples=150, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_push_geometry_on_random_clusters(seed):
    scene = random_cluster(seed)
    result = plan_pushes(scene, 'target', PARAMS.gripper, PARAMS.sip)
    check_push_geometry(scene, result)
    pushed = {p.fruit_id for p in result.pushes}
    for decision in result.decisions:
        assert (decision.action == 'push') == (decision.fruit_id in pushed)
    assert len(result.selected) == len([d for d in result.decisions if d.action != 'dropped'])


@given(d_theta=st.floats(0.0, 1.0), lean=st.floats(-0.3, 0.3))
def test_pushed_pose_keeps_stem_length(d_theta, lean):
    root = np.array([0.0, 0.25, 0.4])
    position = root + 0.12 * np.array([math.sin(lean), 0.0, -math.cos(lean)])
    for direction in (I, -I, J):
        moved = pushed_pose(position, root, direction, d_theta)
        assert np.linalg.norm(moved - root) == pytest.approx(0.12)
        assert (moved - position) @ direction >= -1e-12


# -- sip.strategy: geometric ----------------------------------------------------------------------
from iprompt_ros.planning.clusters import cluster_set, occluded_cluster  # noqa: E402
from iprompt_ros.planning.kinematics import ScaraKinematics  # noqa: E402
from iprompt_ros.planning.occlusion import SweptVolume  # noqa: E402

REACH = ScaraKinematics(GEOMETRIC.arm).reachable
APPROACH = GEOMETRIC.promp.approach_offset


def geometric(scene, sip=None):
    return plan_pushes(scene, 'target', GEOMETRIC.gripper, sip or GEOMETRIC.sip, APPROACH, REACH)


def check_geometric(scene, result, sip=GEOMETRIC.sip):
    """Every fruit in the funnel's way is pushed clear, passed through a gap, or blocked.

    No other fruit is.
    """
    target = scene.fruit('target').position
    volume = SweptVolume.of_target(target, APPROACH, R_G)
    others = [i for i, f in enumerate(scene.ids) if f != 'target']
    in_way = {
        scene.ids[i]
        for i in others
        if volume.fruit_intrudes(scene.positions[i],
                                 occlusion_margins(scene.positions[i], target, sip, R_F)[0],
                                 sip.level_tolerance)
        or volume.stem_intrudes(scene.positions[i], scene.stem_roots[i], sip.occlusion_margin)
    }
    actions = {d.fruit_id: d.action for d in result.decisions}
    assert set(result.selected) == in_way
    for fruit_id in in_way:
        assert actions[fruit_id] in ('push', 'passed', 'blocked')
    assert {f for f, a in actions.items() if a in ('push', 'passed', 'blocked')} == in_way
    assert set(result.blocked) == {f for f, a in actions.items() if a == 'blocked'}
    for push in result.pushes:
        fruit = scene.fruit(push.fruit_id)
        # on the stem's arc, out of the column by the margin (aside of it, or swung above the
        # target's level: seed 14882), the rim behind it along u_p
        assert np.linalg.norm(push.pushed_position - push.root) == pytest.approx(fruit.stem_length)
        assert not volume.fruit_intrudes(push.pushed_position, sip.clearance_margin - 1e-12,
                                         sip.level_tolerance)
        assert push.direction[2] == 0 and np.linalg.norm(push.direction) == pytest.approx(1.0)
        np.testing.assert_allclose(
            push.contact_point, fruit.position - (R_G + R_F) * push.direction
        )
        assert REACH(push.via_points).all()
    for passage in result.passages:
        # the opening rises straight up through the level, clear of every fruit of the level by the
        # rim
        np.testing.assert_allclose(passage.low[:2], passage.high[:2])
        assert passage.low[2] < passage.high[2] < target[2]
        level = [
            i
            for i in others
            if passage.low[2] - 1e-9 <= scene.positions[i, 2] <= passage.high[2] + 1e-9
        ]
        for i in level:
            gap = np.linalg.norm(scene.positions[i, :2] - passage.low[:2])
            assert gap >= R_G + R_F + sip.passage_margin - 1e-9


@pytest.mark.parametrize('name', sorted(EXPECTED))
def test_geometric_strategy_on_bundled_scenes(name):
    scene = Scene.from_yaml(config_path('scenes', f'{name}.yaml'))
    result = geometric(scene)
    assert result.strategy == 'geometric' and not result.blocked
    check_geometric(scene, result)


@settings(max_examples=120, deadline=None)
@given(seed=st.integers(0, 10**6 - 1))
@example(seed=14882)
def test_geometric_strategy_on_generated_clusters(seed):
    scene = occluded_cluster(seed)
    for sip in (GEOMETRIC.sip, dataclasses.replace(GEOMETRIC.sip, passages=False)):
        check_geometric(scene, geometric(scene, sip), sip)


def test_a_fruit_beyond_the_cluster_radius_in_the_column_is_in_the_way():
    # 7 cm straight under the target: outside the 5 cm cluster, but the rising funnel meets it.
    scene = Scene(ids=('target', 'low'), ripe=np.array([True, False]),
                  positions=np.array([[0.0, 0.25, 0.30], [0.005, 0.25, 0.23]]),
                  stem_roots=np.array([[0.0, 0.25, 0.4], [0.06, 0.25, 0.4]]), table_top_z=0.4)
    result = geometric(scene)
    assert 'low' not in plan_pushes(scene, 'target', PARAMS.gripper, PARAMS.sip).cluster
    assert result.selected == ('low',) and 'low' in result.cluster
    assert {d.fruit_id: d.action for d in result.decisions}['low'] in ('push', 'passed')


def test_a_fruit_that_cannot_be_cleared_is_blocked_and_the_plan_says_not_pickable():
    from iprompt_ros.errors import NotPickableError
    from iprompt_ros.planning.planner import IProMPPlanner

    # Four fruits packed around and under the target, stems too short to swing them clear.
    ring = [(0.018, 0.0), (-0.018, 0.0), (0.0, 0.018), (0.0, -0.018)]
    positions = [[0.0, 0.25, 0.33]] + [[x, 0.25 + y, 0.30] for x, y in ring]
    roots = [[0.0, 0.25, 0.4]] + [[x, 0.25 + y, 0.4] for x, y in ring]
    scene = Scene(ids=('target', 'a', 'b', 'c', 'd'), ripe=np.array([True] + [False] * 4),
                  positions=np.array(positions), stem_roots=np.array(roots), table_top_z=0.4)
    # (A passage 5 cm out would get by them: that way is closed here.)
    sip = dataclasses.replace(GEOMETRIC.sip, max_swing=0.05, passages=False)
    result = geometric(scene, sip)
    assert set(result.blocked) and set(result.blocked) <= {'a', 'b', 'c', 'd'}
    assert all('in the funnel' in d.reason for d in result.decisions if d.action == 'blocked')
    planner = IProMPPlanner(GEOMETRIC.replace(**{'sip.max_swing': 0.05, 'sip.passages': False}))
    with pytest.raises(NotPickableError, match='not pickable cleanly') as raised:
        planner.plan(GEOMETRIC.arm.home_position, 'target', scene)
    assert raised.value.blocked == result.blocked


def test_nothing_in_the_way_means_nothing_pushed():
    for scene in cluster_set('tuning', 12):
        if scene.kind == 'control':
            result = geometric(scene)
            assert result.selected == () and result.pushes == () and result.passages == ()
