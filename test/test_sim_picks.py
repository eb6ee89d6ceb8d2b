"""Picks in the simulation: I-ProMP's pushes clear the way, and without them the target is not reached
cleanly. The C_IV and Fig. 7b scenes of the paper, each pushed neighbour touched by Table I's criterion."""

import numpy as np
import pytest

from iprompt_ros.evaluation import evaluate_pick
from iprompt_ros.planner import IProMPPlanner
from iprompt_ros.resources import config_path
from iprompt_ros.scene import Scene
from iprompt_ros.sim.harvester import Harvester

PLANNER = IProMPPlanner()


@pytest.fixture(scope='module')
def harvester():
    with Harvester() as h:
        yield h


@pytest.mark.parametrize('name', ['c_iv', 'fig7b'])
def test_pushing_clears_the_way(harvester, name):
    scene = Scene.from_yaml(config_path('scenes', f'{name}.yaml'))
    pushing = evaluate_pick(harvester, PLANNER, scene, 'target', 'iprompt')
    assert pushing.result.success and pushing.result.outcome == 'cut'
    assert pushing.pushed, 'the occluders are pushed'
    for fruit_id in pushing.pushed:
        row = pushing.table[fruit_id]
        assert row.contact and 0 < row.d_min <= 0.045, f'{fruit_id} not touched: {row}'
        assert pushing.result.neighbour_max_displacement[fruit_id] > 0.02, f'{fruit_id} barely moved'
    assert pushing.clean, pushing.result
    assert pushing.table['target'].d_min < 0.01             # swallowed right under its centre

    without = evaluate_pick(harvester, PLANNER, scene, 'target', 'no_push')
    assert not without.pushed
    assert not without.clean, 'without pushing the target should not be reached cleanly'
    # what goes wrong: an unripe occluder in the funnel, or a knocked or missed target
    assert (without.result.others_inside or not without.result.success
            or without.result.target_displacement > without.knock_tolerance)


def test_every_bundled_scene_is_picked_cleanly_with_pushing(harvester):
    failures = []
    for path in sorted(config_path('scenes').glob('*.yaml')):
        scene = Scene.from_yaml(path)
        for target_id in scene.ripe_ids:
            evaluation = evaluate_pick(harvester, PLANNER, scene, target_id, 'iprompt')
            if not evaluation.clean:
                failures.append((scene.name, target_id, evaluation.result.outcome, evaluation.result.others_inside))
    assert not failures


def test_vertical_baseline_runs(harvester):
    scene = Scene.from_yaml(config_path('scenes', 'c_i_below.yaml'))
    evaluation = evaluate_pick(harvester, PLANNER, scene, 'target', 'vertical')
    assert evaluation.result.success and np.isnan(evaluation.plan_time_s)
