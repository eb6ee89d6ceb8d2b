"""plan_checks: what would break the planner is refused or reported.

Parameter sets inside their ranges that would break the planner are refused before anything is
allocated, numerical failures become PlanError, plans report their quality, impossible detections
are refused.
"""

from __future__ import annotations

import time
import tracemalloc

import numpy as np
import pytest

from iprompt_ros.behaviour.plan_checks import (BoundedPlanner, PlanBudget, build_planner,
                                               check_plausible, check_quality, check_stamp,
                                               plan_cost, plan_quality)
from iprompt_ros.config.params import PlannerParams
from iprompt_ros.config.resources import config_path
from iprompt_ros.errors import IPrompError, ParameterError, PlanError, SceneError
from iprompt_ros.planning.planner import IProMPPlanner
from iprompt_ros.planning.promp import clear_basis_caches
from iprompt_ros.planning.scene import Scene

PARAMS = PlannerParams.default()
FIG7B = Scene.from_yaml(config_path('scenes', 'fig7b.yaml'))
REFERENCES = [
    ('fig7b', FIG7B),
    ('c_i_below', Scene.from_yaml(config_path('scenes', 'c_i_below.yaml'))),
]
#: In range each (basis 2..50, width >= 1e-6, lambda >= 0, n_steps >= 10), singular together: 50
#: one-hot basis functions on six samples, no ridge.
SINGULAR = {
    'promp.regularisation': 0.0,
    'promp.mp1_width': 1e-6,
    'promp.mp1_n_basis': 50,
    'promp.n_steps': 10,
}


@pytest.mark.parametrize(
    'changes',
    [
        {},
        {'promp.n_steps': 600},
        {'promp.mp1_n_basis': 50, 'promp.mp2_n_basis': 50},
        {'demos.n_nominal': 300, 'demos.n_samples': 100},
    ],
)
def test_the_cost_estimate_bounds_what_a_plan_allocates(changes):
    params = PARAMS.replace(**changes)
    clear_basis_caches()
    tracemalloc.start()
    try:
        plan = BoundedPlanner(params, PlanBudget(bytes=1e12, flops=1e15)).plan(
            params.arm.home_position, 'target', FIG7B
        )
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    # start, approach, target: not interior
    estimate = plan_cost(params, len(plan.via_kinds) - 3).bytes
    assert peak <= estimate, (changes, peak, estimate)
    assert estimate < 10 * peak + 2**21, 'an estimate this loose would refuse sensible parameters'


def test_a_plan_beyond_the_budget_is_refused_before_anything_is_allocated():
    # in range; its plan: 160 GB of operators
    huge = PARAMS.replace(**{'promp.n_steps': 100_000})
    assert plan_cost(huge).bytes > 1e11
    tracemalloc.start()
    began = time.perf_counter()
    try:
        with pytest.raises(ParameterError, match='MiB of arrays'):
            BoundedPlanner(huge)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert time.perf_counter() - began < 0.5 and peak < 2 ** 20
    # A plan whose via-points make it too big is refused the same way, before its layout is built.
    planner = BoundedPlanner(PARAMS, PlanBudget(bytes=plan_cost(PARAMS, 1).bytes * 1.01))
    # no push: one interior point
    planner.plan(PARAMS.arm.home_position, 'target', REFERENCES[1][1])
    with pytest.raises(PlanError, match='3 interior via-points would need'):
        planner.plan(PARAMS.arm.home_position, 'target', FIG7B)          # passing n1, n2: three


def test_singular_parameters_are_refused_with_the_reason():
    params = PARAMS.replace(**SINGULAR)
    with pytest.raises(np.linalg.LinAlgError):
        # what killed planner_node inside its parameter callback
        IProMPPlanner(params)
    with pytest.raises(ParameterError, match='LinAlgError'):
        build_planner(params, PlanBudget(), 0.002, REFERENCES)


def test_a_numerical_failure_in_a_plan_is_a_plan_error():
    # MP2 grows to 7 one-hot basis functions for Fig. 7b's 7 via-points with the paper's two
    # pushes, on 5 samples: singular only for plans with pushes; the scene without one plans.
    params = PARAMS.replace(
        **{
            'promp.regularisation': 0.0,
            'promp.mp2_width': 1e-6,
            'promp.mp2_n_basis': 2,
            'promp.n_steps': 10,
            'sip.strategy': 'paper',
        }
    )
    planner = BoundedPlanner(params)
    planner.plan(params.arm.home_position, 'target', REFERENCES[1][1])
    with pytest.raises(PlanError, match='numerical failure planning target: LinAlgError'):
        planner.plan(params.arm.home_position, 'target', FIG7B)
    with pytest.raises(ParameterError, match='reference scene fig7b'):
        build_planner(params, PlanBudget(), 0.002, REFERENCES)


def test_a_plan_reports_its_quality_and_one_that_misses_is_refused():
    planner = IProMPPlanner()
    plan = planner.plan(PARAMS.arm.home_position, 'target', FIG7B)
    quality = check_quality(plan, planner.kinematics, 0.002)
    assert quality.kinds == plan.via_kinds and quality.target_miss < 1e-5
    np.testing.assert_allclose(quality.errors, plan.via_errors, atol=1e-9)   # nothing clipped
    # The paper's five MP2 basis functions cannot pass the seven via-points of its two pushes:
    # centimetres off.
    paper = PARAMS.replace(**{'promp.mp2_grow_basis': False, 'sip.strategy': 'paper'})
    coarse = IProMPPlanner(paper)
    missed = coarse.plan(PARAMS.arm.home_position, 'target', FIG7B)
    assert plan_quality(missed, coarse.kinematics).worst[1] > 0.01
    with pytest.raises(
        PlanError, match=r'misses its \S+ point by [0-9.]+ mm .* beyond plan_tolerance 2.00 mm'
    ):
        check_quality(missed, coarse.kinematics, 0.002)
    with pytest.raises(ParameterError, match='reference scene fig7b: the plan to target misses'):
        build_planner(paper, PlanBudget(), 0.002, REFERENCES)
    assert build_planner(paper, PlanBudget(), 0.05, REFERENCES).params == paper


def test_a_clipped_path_counts_in_the_quality():
    planner = IProMPPlanner()
    plan = planner.plan(PARAMS.arm.home_position, 'target', FIG7B)
    # The executed path is what the joints do: move the last joint sample and the target is missed.
    joints = plan.joint_positions.copy()
    joints[-1, 0] += 0.01
    moved = type(plan)(**{**plan.__dict__, 'joint_positions': joints})
    assert abs(plan_quality(moved, planner.kinematics).target_miss - 0.01) < 1e-6


# direct, and through the KD-tree beyond 64 fruits
@pytest.mark.parametrize('count', [3, 200])
def test_fruits_inside_each_other_are_refused(count):
    rng = np.random.default_rng(0)
    positions = np.stack(
        [np.arange(count) * 0.04, np.full(count, 0.25), np.full(count, 0.3)], axis=1
    )
    scene = Scene.from_detections(
        positions, np.tile([0.0, 0.0, 1.0], (count, 1)), np.arange(count) == 0, 0.4
    )
    check_plausible(scene, 0.015, 0.015)                       # 40 mm apart: fine
    inside = positions.copy()
    inside[count - 1] = inside[count - 2] + rng.normal(0.0, 1e-3, 3)
    scene = Scene.from_detections(
        inside, np.tile([0.0, 0.0, 1.0], (count, 1)), np.arange(count) == 0, 0.4
    )
    ids = scene.ids
    with pytest.raises(
        SceneError, match=f'fruits {ids[count - 2]} and {ids[count - 1]} are [0-9.]+ mm apart'
    ):
        check_plausible(scene, 0.015, 0.015)
    # a tolerance of 2 r_f_max turns it off
    check_plausible(scene, 0.015, 0.03)
    for name, reference in REFERENCES:
        check_plausible(reference, 0.015, 0.015)


def test_stale_and_future_detections_are_refused():
    check_stamp(99.5, 100.0, 10.0, 2.0)
    with pytest.raises(SceneError, match='old, beyond max_detection_age'):
        check_stamp(100.0 - 3.15e9, 100.0, 10.0, 2.0)          # a century
    with pytest.raises(SceneError, match='in the future'):
        check_stamp(103.0, 100.0, 10.0, 2.0)
    with pytest.raises(IPrompError):
        check_stamp(float('nan'), 100.0, 10.0, 2.0)


def test_detections_on_another_clock_are_told_how_to_stamp():
    """Wall-clock stamps (1.8e9 s) on a simulation's clock (60 s), and the other way round."""
    for stamp, now in ((1.8e9, 60.0), (60.0, 1.8e9)):
        with pytest.raises(SceneError, match='use_sim_time true') as refused:
            check_stamp(stamp, now, 10.0, 2.0)
        assert "another clock than the node's" in str(refused.value)
    with pytest.raises(SceneError) as late:
        check_stamp(80.0, 100.0, 10.0, 2.0)                    # a late frame: no hint
    assert 'another clock' not in str(late.value)
