"""The whole plan (Algorithm 2): via-points met, joint and speed limits held, cyclic picking."""

import dataclasses

import numpy as np
import pytest

from iprompt_ros.config.params import PlannerParams
from iprompt_ros.config.resources import config_path, scene_paths
from iprompt_ros.errors import (IPrompError, NotPickableError, ParameterError, TargetError,
                                WorkspaceError)
from iprompt_ros.planning.clusters import random_cluster
from iprompt_ros.planning.picking import next_target, pick_order
from iprompt_ros.planning.planner import IProMPPlanner
from iprompt_ros.planning.scene import Scene

from helpers.optional import require

require('hypothesis')
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

PLANNER = IProMPPlanner()
PAPER = IProMPPlanner(PLANNER.params.replace(**{'sip.strategy': 'paper'}))
HOME = PLANNER.params.arm.home_position
PLANNERS = {
    'optimal': PLANNER,
    'uniform': IProMPPlanner(PLANNER.params.replace(**{'timing.mode': 'uniform'})),
}


def scene(name):
    return Scene.from_yaml(config_path('scenes', f'{name}.yaml'))


def check_plan(plan, planner=PLANNER):
    n = len(plan.times)
    assert plan.positions.shape == (n, 3) and plan.covariances.shape == (n, 3, 3)
    assert (
        plan.joint_positions.shape
        == plan.joint_velocities.shape
        == plan.joint_accelerations.shape
        == (n, 3)
    )
    assert plan.via_points.shape == (len(plan.via_times), 3) == (len(plan.via_kinds), 3)
    assert np.all(np.diff(plan.times) > 0) and plan.times[0] == 0.0
    assert np.all(np.diff(plan.via_times) > 0)
    # every via-point is met, at its time, by the executed (sampled) path
    assert plan.via_errors.max() < 1e-4
    for point, t in zip(plan.via_points, plan.via_times):
        i = int(np.argmin(np.abs(plan.times - t)))
        assert abs(plan.times[i] - t) < 1e-9
        assert np.linalg.norm(plan.positions[i] - point) < 1e-4
    kin = planner.kinematics
    assert kin.within_limits(plan.joint_positions).all()
    assert np.all(np.abs(plan.joint_velocities) <= kin.velocity_max * (1 + 1e-9))
    assert np.all(np.abs(plan.joint_accelerations) <= kin.acceleration_max * (1 + 1e-9))
    if not plan.clipped:
        np.testing.assert_allclose(kin.forward(plan.joint_positions), plan.positions, atol=1e-9)
    np.testing.assert_allclose(plan.covariances, plan.covariances.transpose(0, 2, 1), atol=1e-15)
    assert np.linalg.eigvalsh(plan.covariances).min() > -1e-12
    assert (
        plan.via_kinds[0] == 'start'
        and plan.via_kinds[1] == 'approach'
        and plan.via_kinds[-1] == 'target'
    )
    np.testing.assert_allclose(plan.via_points[-1], plan.target)
    np.testing.assert_allclose(
        plan.approach_point, plan.target - [0, 0, planner.params.promp.approach_offset]
    )


@pytest.mark.parametrize('mode', PLANNERS)
@pytest.mark.parametrize('path', scene_paths(), ids=lambda p: p.stem)
def test_every_bundled_scene(path, mode):
    planner = PLANNERS[mode]
    for plan in planner.plan_all(Scene.from_yaml(path)):
        assert plan.timing == mode
        check_plan(plan, planner)


def test_fig7b_plan_content_geometric():
    # Fig. 7b's two occluders hang at one level with a gap beside them: the opening rises through
    # it.
    plan = PLANNER.plan(HOME, 'target', scene('fig7b'))
    assert plan.via_kinds == (
        'start',
        'approach',
        'pass_low:n2+n1',
        'pass_high:n2+n1',
        'below_target',
        'target',
    )
    assert plan.pushes == () and len(plan.sip.passages) == 1
    passage = plan.sip.passages[0]
    np.testing.assert_allclose(plan.via_points[2:4], [passage.low, passage.high])
    check_plan(plan)


def test_fig7b_plan_content():
    plan = PAPER.plan(HOME, 'target', scene('fig7b'))
    assert plan.via_kinds == (
        'start',
        'approach',
        'contact:n2',
        'release:n2',
        'contact:n1',
        'release:n1',
        'below_target',
        'target',
    )
    # Each push's contact then release, pushes in the order the rising funnel meets them,
    # below-target last.
    contacts = [plan.via_points[plan.via_kinds.index(f'contact:{p}'), 2] for p in ('n2', 'n1')]
    assert contacts[0] <= contacts[1]
    assert [p.fruit_id for p in plan.pushes] == ['n2', 'n1']
    assert plan.plan_time_s > 0
    assert plan.time_scales[0] >= 1.0 and plan.time_scales[1] >= 1.0
    data = plan.to_dict()
    assert (
        data['target'] == 'target'
        and len(data['pushes']) == 2
        and len(data['times']) == len(plan.times)
    )


def test_learning_in_closed_form_equals_learning_from_demonstrations():
    goal = scene('fig7b').fruit('target').position
    for n_basis in (5, 8):
        for literal, folded in zip(PLANNER.learn(np.array(HOME), goal, n_basis),
                                   PLANNER.learn_folded(np.array(HOME), goal, n_basis)):
            np.testing.assert_allclose(folded.mean_w, literal.mean_w, atol=1e-12)
            np.testing.assert_allclose(folded.cov_w, literal.cov_w, atol=1e-14)
            np.testing.assert_allclose(folded.obs_cov, literal.obs_cov, atol=1e-16)


def test_cyclic_picking():
    plans = PLANNER.plan_all(scene('c_iii'))
    assert [p.target_id for p in plans] == ['target', 'ripe2']
    np.testing.assert_allclose(plans[0].start, HOME)
    np.testing.assert_allclose(plans[1].start, plans[0].target)
    assert 'target' not in plans[1].sip.cluster


@pytest.mark.parametrize('seed', range(12))
def test_one_target_order_nearest_to_where_the_pick_starts(seed):
    """The node's rule holds: the nearest ripe fruit to the start, first in scene order on a tie.

    It is checked by brute force on random clusters with extra ripe fruits: from home each time it
    is the order by distance from home (the evaluation's), chained it starts each pick at the last
    target.
    """
    rng = np.random.default_rng(seed)
    base = random_cluster(seed)
    ripe = rng.random(len(base)) < 0.6
    ripe[base.index(base.ripe_ids[0])] = True
    scene_ = Scene(ids=base.ids, ripe=ripe, positions=base.positions, stem_roots=base.stem_roots,
                   stiffness=base.stiffness, table_top_z=base.table_top_z, name=base.name)
    start = np.asarray(HOME, dtype=float)
    distance = {f: float(np.linalg.norm(scene_.fruit(f).position - start))
                for f in scene_.ripe_ids}
    assert pick_order(scene_, start, chain=False) == sorted(scene_.ripe_ids, key=distance.get)
    assert next_target(scene_, start) == min(scene_.ripe_ids, key=distance.get)
    chained, left, at = pick_order(scene_, start), list(scene_.ripe_ids), start
    for fruit in chained:
        assert fruit == min(left, key=lambda f: np.linalg.norm(scene_.fruit(f).position - at))
        left.remove(fruit)
        at = scene_.fruit(fruit).position
    assert not left
    with pytest.raises(TargetError):
        next_target(dataclasses.replace(scene_, ripe=np.zeros(len(scene_), dtype=bool)), start)


def test_pushing_off_conditions_only_at_start_p_bs_and_target():
    planner = IProMPPlanner(PLANNER.params.replace(**{'sip.pushing': False}))
    plan = planner.plan(HOME, 'target', scene('fig7b'))
    assert plan.via_kinds == ('start', 'approach', 'target') and plan.pushes == ()
    check_plan(plan, planner)


def test_paper_basis_count_misses_via_points_with_two_pushes():
    planner = IProMPPlanner(PAPER.params.replace(**{'promp.mp2_grow_basis': False}))
    plan = planner.plan(HOME, 'target', scene('fig7b'))
    assert planner.mp2_basis_count(7) == 5
    assert plan.via_errors.max() > 1e-3      # why promp.mp2_grow_basis is on by default
    assert PLANNER.mp2_basis_count(7) == 7


def test_clipping_to_joint_limits_is_reported():
    # The path from home dips below the start's height before rising; a z limit between the two
    # clips it.
    reference = PLANNER.plan(HOME, 'target', scene('fig7b'))
    dip = reference.joint_positions[:, 0].min()
    assert dip < HOME[2]
    limit = 0.5 * (dip + HOME[2])
    low = list(PLANNER.params.arm.position_min)
    low[0] = limit
    planner = IProMPPlanner(PLANNER.params.replace(**{'arm.position_min': low}))
    plan = planner.plan(HOME, 'target', scene('fig7b'))
    assert plan.clipped and plan.clipped_samples > 0
    assert plan.joint_positions[:, 0].min() == pytest.approx(limit)
    assert planner.kinematics.within_limits(plan.joint_positions).all()
    assert not reference.clipped


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), mode=st.sampled_from(sorted(PLANNERS)))
def test_random_clusters(seed, mode):
    scene = random_cluster(seed)
    check_plan(PAPER.plan(HOME, 'target', scene))
    try:
        plan = PLANNERS[mode].plan(HOME, 'target', scene)
    except NotPickableError as exc:          # said, with the fruits that no push clears
        assert exc.blocked and set(exc.blocked) == set(exc.sip.blocked)
    else:
        check_plan(plan, PLANNERS[mode])


@settings(max_examples=25, deadline=None)
@given(n_steps=st.integers(10, 400))
def test_any_sample_count(n_steps):
    planner = IProMPPlanner(PLANNER.params.replace(**{'promp.n_steps': n_steps}))
    plan = planner.plan(HOME, 'target', scene('fig7b'))
    check_plan(plan, planner)
    assert len(plan.times) >= n_steps


def lone_fruit(fruit_id: str, position: list[float]) -> Scene:
    """Return a scene of one ripe fruit hanging straight down from a 0.4 m high table top."""
    return Scene.from_dict({'table_top_z': 0.4, 'fruits': [
        {'id': fruit_id, 'ripe': True, 'position': position,
         'stem_root': [position[0], position[1], 0.4]}]})


class TestBadInput:
    def test_target_outside_workspace(self):
        far = lone_fruit('far', [0.6, 0.3, 0.3])
        with pytest.raises(WorkspaceError, match='target far .* outside the arm'):
            PLANNER.plan(HOME, 'far', far)

    def test_target_behind_the_arm(self):
        behind = lone_fruit('b', [0.1, -0.2, 0.3])
        with pytest.raises(WorkspaceError, match='target b .* outside the limits'):
            PLANNER.plan(HOME, 'b', behind)

    def test_p_bs_below_the_z_travel(self):
        low = lone_fruit('low', [0.0, 0.25, 0.05])
        with pytest.raises(WorkspaceError, match='approach point p_bs of low'):
            PLANNER.plan(HOME, 'low', low)

    @pytest.mark.parametrize('target, error', [('n1', TargetError), ('ghost', TargetError)])
    def test_bad_target(self, target, error):
        with pytest.raises(error):
            PLANNER.plan(HOME, target, scene('c_iv'))

    @pytest.mark.parametrize('start', [[np.nan, 0.2, 0.1], [0.0, np.inf, 0.1], [0.0, 0.2]])
    def test_bad_start(self, start):
        with pytest.raises(IPrompError, match='start'):
            PLANNER.plan(start, 'target', scene('c_iv'))

    @pytest.mark.parametrize('name, value, message', [
        ('promp.switch_time', 1.0, r'switch_time t1 = 1.0 must lie in \(0, T\)'),
        ('promp.switch_time', 0.0, r'must lie in \(0, T\)'),
        ('promp.mp1_width', 0.0, 'promp.mp1_width = 0.0 is below its minimum'),
        ('promp.mp2_width', -0.1, 'promp.mp2_width'),
        ('promp.mp1_n_basis', 2.5, 'must be an integer'),
        ('gripper.opening_radius', float('nan'), 'not finite'),
        ('arm.position_min', [0.0, 0.0], 'must have 3 elements'),
        ('demos.layout', 'cube', 'not one of'),
    ])
    def test_bad_parameters(self, name, value, message):
        with pytest.raises(ParameterError, match=message):
            PLANNER.params.replace(**{name: value})

    def test_unknown_parameter(self):
        with pytest.raises(ParameterError, match='unknown parameter'):
            PlannerParams.from_flat({'promp.colour': 1}, base=PLANNER.params)


def test_a_planner_reused_across_scenes_plans_as_a_fresh_one():
    """The planner keeps prepared conditionings and sample layouts between plans.

    Reuse changes nothing.
    """
    reused = IProMPPlanner()
    names = ['fig7b', 'c_iv', 'c_i_below', 'fig7b', 'c_vi', 'c_iv']
    for name in names:
        mine = reused.plan(HOME, 'target', scene(name))
        fresh = IProMPPlanner().plan(HOME, 'target', scene(name))
        np.testing.assert_array_equal(mine.positions, fresh.positions)
        np.testing.assert_array_equal(mine.covariances, fresh.covariances)
        np.testing.assert_array_equal(mine.joint_positions, fresh.joint_positions)
        np.testing.assert_array_equal(mine.times, fresh.times)


def test_plan_covariances_are_the_conditioned_promps():
    """The cached path covariance plus Sigma_x is Eq. (4) of the conditioned ProMPs.

    Eq. (4) is computed afresh for the check.
    """
    planner = IProMPPlanner()
    plan = planner.plan(HOME, 'target', scene('fig7b'))
    mp1, mp2 = planner.learn(
        np.array(HOME), plan.target, planner.mp2_basis_count(len(plan.via_points) - 1)
    )
    pp = planner.params.promp
    mp1 = mp1.condition(np.array([0.0, 1.0]), plan.via_points[:2], pp.desired_variance)
    mp2 = mp2.condition(
        np.linspace(0, 1, len(plan.via_points) - 1), plan.via_points[1:], pp.desired_variance
    )
    n1 = len(planner._mp1_phases) - 1
    grid = planner._mp2_layout(len(plan.via_points) - 3).grid
    expected = np.concatenate([mp1.cov(planner._mp1_phases[:-1]), mp2.cov(grid)])
    np.testing.assert_allclose(plan.covariances, expected, rtol=1e-6, atol=1e-15)
    np.testing.assert_allclose(plan.positions[:n1], mp1.mean(planner._mp1_phases[:-1]), atol=1e-9)


def _push(fruit_id, contact_z, release_z):
    from iprompt_ros.planning.sip import Push
    z = np.zeros(3)
    return Push(
        fruit_id=fruit_id,
        position=z,
        root=z,
        stem_length=0.1,
        theta_0=0.0,
        lean=0.0,
        theta=0.3,
        d_theta=0.3,
        displacement=0.03,
        direction=np.array([1.0, 0, 0]),
        direction_name='v1',
        pushed_position=z,
        contact_point=np.array([0.0, 0.0, contact_z]),
        release_point=np.array([0.05, 0.0, release_z]),
    )


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.floats(0.2, 0.4), st.floats(-0.05, 0.05)), min_size=0, max_size=4),
       st.floats(0.2, 0.4))
def test_mp2_interior_keeps_each_push_together_and_below_target_last(pushes, below_z):
    # A release point may lie below its own contact point (a stem swung up and then down the arc),
    # or below the next push's contact: the order is still contact, release per push, then
    # below-target.
    from iprompt_ros.planning.planner import mp2_interior
    made = [_push(f'n{i}', z, z + dz) for i, (z, dz) in enumerate(pushes)]
    points, kinds, variances = mp2_interior(made, np.array([0.0, 0.0, below_z]), 1e-8, 2e-8)
    assert len(points) == len(kinds) == len(variances) == 2 * len(made) + 1
    assert kinds[-1] == 'below_target' and variances[-1] == 2e-8
    order = [k.split(':')[1] for k in kinds[:-1:2]]
    for i, fruit in enumerate(order):
        assert kinds[2 * i] == f'contact:{fruit}' and kinds[2 * i + 1] == f'release:{fruit}'
    contact_z = points[:-1:2, 2]
    assert np.all(np.diff(contact_z) >= 0)
    no_below, no_below_kinds, _ = mp2_interior(made, None, 1e-8, 2e-8)
    assert no_below_kinds == kinds[:-1] and np.array_equal(no_below, points[:-1])


def test_an_unsure_target_is_met_above_its_estimate_and_the_truth_as_before():
    """tracking.target_rise_sigmas: the plan ends k sigma above the estimate; the beams stop it."""
    scene = Scene.from_yaml(config_path('scenes', 'c_iv.yaml'))
    params = PlannerParams.default().replace(**{'tracking.target_rise_sigmas': 2.0})
    planner = IProMPPlanner(params)
    exact = planner.plan(HOME, 'target', scene)
    assert exact.positions[-1] == pytest.approx(scene.fruit('target').position, abs=1e-6)
    sigma = 0.0015
    unsure = dataclasses.replace(scene, sigmas=np.full(len(scene), sigma))
    plan = planner.plan(HOME, 'target', unsure)
    np.testing.assert_allclose(plan.positions[-1], scene.fruit('target').position
                               + [0.0, 0.0, 2.0 * sigma], atol=1e-6)
    # where the plan aims (what the closed loop compares against) is still the estimate
    np.testing.assert_array_equal(plan.target, scene.fruit('target').position)
