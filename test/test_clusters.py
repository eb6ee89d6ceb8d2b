"""Generated clusters: kinds, splits, reproducibility and the geometry they promise."""

import math

import numpy as np
import pytest

from iprompt_ros.config.params import PlannerParams
from iprompt_ros.planning.clusters import (CONTROL, KINDS, SPLITS, cluster_kind, cluster_set,
                                           occluded_cluster, split_seeds)
from iprompt_ros.planning.kinematics import ScaraKinematics

from helpers.optional import require

require('hypothesis')
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

KINEMATICS = ScaraKinematics(PlannerParams.default().arm)


def test_splits_are_disjoint_and_kinds_cycle():
    tuning, held_out = split_seeds('tuning', 1000), split_seeds('held_out', 1000)
    assert not set(tuning) & set(held_out)
    assert set(SPLITS) == {'tuning', 'held_out'}
    assert [cluster_kind(s) for s in held_out[:len(KINDS)]] == list(KINDS)
    with pytest.raises(ValueError, match='unknown split'):
        split_seeds('test', 3)
    scenes = cluster_set('held_out', 12)
    assert [s.kind for s in scenes] == list(KINDS) * 2
    assert [s.name for s in scenes[:2]] == [
        f'below_{SPLITS["held_out"]}',
        f'front_{SPLITS["held_out"] + 1}',
    ]


def test_the_same_seed_gives_the_same_cluster():
    a, b = occluded_cluster(1234), occluded_cluster(1234)
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.stiffness, b.stiffness)
    assert not np.allclose(occluded_cluster(1235).positions[0], a.positions[0])


def test_a_scene_file_keeps_the_kind(tmp_path):
    import yaml

    from iprompt_ros.planning.scene import Scene
    scene = occluded_cluster(7)
    path = tmp_path / 'c.yaml'
    path.write_text(yaml.safe_dump(scene.to_dict()))
    assert Scene.from_yaml(path).kind == scene.kind == cluster_kind(7)


@settings(max_examples=120, deadline=None)
@given(seed=st.integers(0, 2 * 10**6))
def test_cluster_geometry(seed):
    scene = occluded_cluster(seed)
    target = scene.fruit('target')
    n = len(scene) - 1
    assert 1 <= n <= 4 and scene.ripe.tolist() == [True] + [False] * n
    # the target and the approach under it are reachable; its stem within the stated range
    assert KINEMATICS.reachable(np.array([target.position, target.position - [0, 0, 0.1]])).all()
    assert 0.08 - 1e-9 <= target.stem_length <= 0.20 + 1e-9
    lean = math.acos(-(target.position - target.stem_root)[2] / target.stem_length)
    assert lean <= math.radians(30) + 1e-9
    centres = scene.positions
    gaps = np.linalg.norm(centres[:, None] - centres[None], axis=-1) + np.eye(len(scene))
    assert gaps.min() >= 0.03 + 0.001 - 1e-9                          # fruits never overlap
    np.testing.assert_allclose(scene.stem_roots[:, 2], scene.table_top_z)
    assert np.all(scene.stiffness >= 0.1 - 1e-12) and np.all(scene.stiffness <= 1.0 + 1e-12)
    offsets = centres[1:] - target.position
    if scene.kind == CONTROL:
        assert np.all(np.hypot(offsets[:, 0], offsets[:, 1]) >= 0.07 * math.cos(0) - 1e-9)
    else:
        # every neighbour hangs 0-30 mm (surface to surface) from the target, in the kind's
        # direction
        distance = np.linalg.norm(offsets, axis=1)
        assert np.all(distance >= 0.03 - 1e-9) and np.all(distance <= 0.06 + 1e-9)
        if scene.kind == 'below':
            assert np.all(offsets[:, 2] < 0)
        elif scene.kind == 'above':
            assert np.all(offsets[:, 2] > 0)
        elif scene.kind == 'front':
            assert np.all(offsets[:, 1] < 0)


def test_a_target_without_room_for_its_neighbours_is_drawn_again():
    # Seed 309 (above) drew its target 8 cm under the table top: no neighbour fitted above it, and
    # the cluster came out empty (found by hypothesis). Such a seed is drawn again; others are
    # unchanged.
    scene = occluded_cluster(309)
    assert scene.kind == 'above' and len(scene.ids) >= 2
