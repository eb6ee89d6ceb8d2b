"""Scenes as data: the bundled files, detections, random clusters, and every kind of bad scene."""

import numpy as np
import pytest

from iprompt_ros.config.resources import config_path, scene_paths
from iprompt_ros.errors import SceneError, ShapeError
from iprompt_ros.planning.clusters import random_cluster, with_row
from iprompt_ros.planning.scene import Scene, stem_root_on_table

from helpers.optional import require

require('hypothesis')
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

EXPECTED_SCENES = {
    'c_i_above',
    'c_i_below',
    'c_i_level',
    'c_ii_above',
    'c_ii_below',
    'c_ii_level',
    'c_iii',
    'c_iv',
    'c_vi',
    'fig7a',
    'fig7b',
    'fig7c',
}


def good_entry(**changes):
    entry = {'id': 'a', 'ripe': True, 'position': [0.0, 0.25, 0.3], 'stem_root': [0.0, 0.25, 0.4]}
    entry.update(changes)
    return entry


def scene_dict(*fruits, table_top_z=0.4):
    return {'frame_id': 'arm_base', 'table_top_z': table_top_z, 'fruits': list(fruits)}


def test_every_configuration_of_fig3_and_fig7_is_bundled():
    assert {p.stem for p in scene_paths()} == EXPECTED_SCENES


@pytest.mark.parametrize('path', scene_paths(), ids=lambda p: p.stem)
def test_bundled_scene_is_valid(path):
    scene = Scene.from_yaml(path)
    assert scene.ripe_ids, 'every scene has a ripe fruit to pick'
    np.testing.assert_allclose(scene.stem_roots[:, 2], scene.table_top_z)
    assert np.all(scene.positions[:, 2] < scene.table_top_z)
    gaps = np.linalg.norm(scene.positions[:, None] - scene.positions[None], axis=2) + np.eye(
        len(scene)
    )
    assert gaps.min() >= 0.03 - 1e-9, 'fruits of radius 1.5 cm do not overlap'
    assert scene.description


def test_round_trip_through_dict():
    scene = Scene.from_yaml(config_path('scenes', 'c_iv.yaml'))
    again = Scene.from_dict(scene.to_dict(), name='again')
    assert again.ids == scene.ids
    np.testing.assert_allclose(again.positions, scene.positions)
    np.testing.assert_allclose(again.stem_roots, scene.stem_roots)
    assert again.fruit('n1').stiffness == scene.fruit('n1').stiffness == 0.5


def test_fruit_geometry():
    fruit = Scene.from_yaml(config_path('scenes', 'c_iv.yaml')).fruit('n1')
    assert fruit.stem_length == pytest.approx(np.linalg.norm(fruit.stem_root - fruit.position))
    assert np.linalg.norm(fruit.stem_direction) == pytest.approx(1.0)
    assert fruit.stem_direction[2] > 0


def test_from_detections_finds_roots_on_the_table():
    positions = np.array([[0.0, 0.25, 0.3], [0.02, 0.25, 0.26]])
    directions = np.array([[0.0, 0.0, 1.0], [-0.1, 0.0, 1.0]])
    scene = Scene.from_detections(positions, directions, np.array([True, False]), 0.4)
    np.testing.assert_allclose(scene.stem_roots, [[0.0, 0.25, 0.4], [0.02 - 0.014, 0.25, 0.4]])
    np.testing.assert_allclose(
        scene.stem_directions[1], directions[1] / np.linalg.norm(directions[1])
    )


def test_without():
    scene = Scene.from_yaml(config_path('scenes', 'c_iii.yaml'))
    rest = scene.without(['target'])
    assert 'target' not in rest and len(rest) == len(scene) - 1
    assert rest.ripe_ids == ['ripe2']


def test_sigmas_default_to_the_truth_follow_their_fruits_and_are_checked():
    import dataclasses

    scene = Scene.from_yaml(config_path('scenes', 'c_iii.yaml'))
    assert not scene.sigmas.any() and scene.sigmas.shape == (len(scene),)
    sigmas = np.arange(len(scene)) * 1e-3
    unsure = dataclasses.replace(scene, sigmas=sigmas)
    rest = unsure.without(['target'])
    keep = [i for i, name in enumerate(scene.ids) if name != 'target']
    np.testing.assert_array_equal(rest.sigmas, sigmas[keep])
    with pytest.raises(SceneError, match='sigmas'):
        dataclasses.replace(scene, sigmas=-sigmas - 1e-3)
    with pytest.raises(ShapeError, match='sigmas'):
        dataclasses.replace(scene, sigmas=sigmas[:1])


class TestBadScenes:
    @pytest.mark.parametrize(
        'entry, message',
        [
            (good_entry(position=[float('nan'), 0.25, 0.3]), 'fruit a: position .* is not finite'),
            (
                good_entry(stem_root=[0.0, float('inf'), 0.4]),
                'fruit a: stem_root .* is not finite',
            ),
            (good_entry(position=[1e300, 0.25, 0.3]), 'fruit a: position .* is beyond'),
            (
                good_entry(stem_root=[0.0, 0.25, 0.35]),
                'fruit a: stem root z = 0.35 does not reach the table top',
            ),
            (
                good_entry(position=[0.0, 0.25, 0.45], stem_root=[0.0, 0.25, 0.4]),
                'fruit a: centre z = 0.45 is not below',
            ),
            (good_entry(position=[0.0, 0.25]), 'fruit a: position must be 3 numbers'),
            (good_entry(position='here'), 'fruit a: position must be 3 numbers'),
            (good_entry(ripe='yes'), 'fruit a: ripe must be true or false'),
            (good_entry(stiffness=-1.0), 'fruit a: stiffness -1.0 must be positive'),
        ],
    )
    def test_bad_fruit_names_it(self, entry, message):
        with pytest.raises(SceneError, match=message):
            Scene.from_dict(scene_dict(entry))

    def test_missing_field(self):
        entry = good_entry()
        del entry['stem_root']
        with pytest.raises(SceneError, match='fruit a: field stem_root is missing'):
            Scene.from_dict(scene_dict(entry))

    def test_empty_scene(self):
        with pytest.raises(SceneError, match='has no fruits'):
            Scene.from_dict(scene_dict(), name='empty')

    def test_duplicate_ids(self):
        with pytest.raises(SceneError, match='fruit id a appears more than once'):
            Scene.from_dict(scene_dict(good_entry(), good_entry(position=[0.1, 0.25, 0.3],
                                                                stem_root=[0.1, 0.25, 0.4])))

    def test_not_a_mapping_and_missing_file(self, tmp_path):
        bad = tmp_path / 'bad.yaml'
        bad.write_text('- just\n- a list\n')
        with pytest.raises(SceneError, match='expected a mapping'):
            Scene.from_yaml(bad)
        with pytest.raises(SceneError, match='cannot read scene'):
            Scene.from_yaml(tmp_path / 'missing.yaml')
        bad.write_text('fruits: [\n')
        with pytest.raises(SceneError, match='cannot read scene'):
            Scene.from_yaml(bad)

    @pytest.mark.parametrize('direction', [[0.0, 0.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0],
                                           [float('nan'), 0.0, 1.0]])
    def test_stem_that_never_reaches_the_table(self, direction):
        with pytest.raises(
            SceneError, match='fruit 0: stem direction .* does not reach the table top'
        ):
            stem_root_on_table(np.array([[0.0, 0.25, 0.3]]), np.array([direction]), 0.4)

    def test_shapes(self):
        with pytest.raises(ShapeError):
            Scene(ids=('a',), ripe=np.array([True]), positions=np.zeros((1, 2)),
                  stem_roots=np.zeros((1, 3)), table_top_z=0.4)
        with pytest.raises(ShapeError):
            Scene(ids=('a', 'b'), ripe=np.array([True]), positions=np.zeros((2, 3)),
                  stem_roots=np.zeros((2, 3)), table_top_z=0.4)

    def test_arrays_are_read_only(self):
        scene = Scene.from_yaml(config_path('scenes', 'c_iv.yaml'))
        with pytest.raises(ValueError):
            scene.positions[0, 0] = 1.0


class TestRandomClusters:
    @settings(max_examples=60, deadline=None)
    @given(seed=st.integers(0, 2**31 - 1))
    def test_valid_and_reproducible(self, seed):
        scene = random_cluster(seed)
        again = random_cluster(seed)
        np.testing.assert_array_equal(scene.positions, again.positions)
        assert scene.ripe_ids == ['target'] and 2 <= len(scene) <= 5
        gaps = np.linalg.norm(scene.positions[:, None] - scene.positions[None], axis=2) + np.eye(
            len(scene)
        )
        assert gaps.min() >= 0.03
        distance = np.linalg.norm(scene.positions[1:] - scene.positions[0], axis=1)
        assert np.all(distance <= 0.05 + 1e-12)
        np.testing.assert_allclose(scene.stem_roots[:, 2], scene.table_top_z)

    def test_seeds_differ(self):
        assert not np.allclose(random_cluster(1).positions[0], random_cluster(2).positions[0])

    def test_with_row_adds_far_fruits_that_do_not_overlap(self):
        base = Scene.from_yaml(config_path('scenes', 'fig7b.yaml'))
        scene = with_row(base, 1000, seed=0)
        assert len(scene) == 1000 and scene.ids[:3] == base.ids
        row = scene.positions[len(base):]
        assert row[:, 0].min() >= 0.5
        pairs = scene.kdtree.query_pairs(0.03 - 1e-9)
        assert not pairs


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(1, 200), radius=st.floats(0.001, 0.3))
def test_neighbours_direct_and_through_the_tree_agree(seed, n, radius):
    rng = np.random.default_rng(seed)
    positions = rng.uniform([-0.2, 0.1, 0.1], [0.2, 0.4, 0.39], size=(n, 3))
    roots = positions.copy()
    roots[:, 2] = 0.4
    scene = Scene(
        ids=tuple(map(str, range(n))),
        ripe=np.ones(n, bool),
        positions=positions,
        stem_roots=roots,
        table_top_z=0.4,
    )
    point = positions[0]
    expected = sorted(scene.kdtree.query_ball_point(point, radius))
    assert sorted(scene.neighbours(point, radius)) == expected


# -- hostile scene files --------------------------------------------------------------------------
def alias_bomb(levels: int = 9, width: int = 9) -> str:
    """Return a few hundred bytes of nested aliases that describe width ** levels nodes.

    This is a "billion laughs".
    """
    lines = ['a0: &a0 ["x", "x", "x", "x", "x", "x", "x", "x", "x"]']
    for level in range(1, levels):
        lines.append(f'a{level}: &a{level} [' + ', '.join([f'*a{level - 1}'] * width) + ']')
    return '\n'.join(lines) + f'\ntable_top_z: 0.4\nfruits: *a{levels - 1}\n'


@pytest.mark.parametrize(
    'text, words',
    [
        (alias_bomb(), 'nodes once its aliases are expanded'),
        ('table_top_z: 0.4\nfruits: ' + '[' * 200 + ']' * 200 + '\n', 'nested more than'),
        ('table_top_z: 0.4\nfruits: &f [*f]\n', 'recursive'),
        ('table_top_z: 0.4\nfruits: [\n', 'not YAML'),
        (
            'table_top_z: 0.4\nfruits:\n  - '
            + '\n  - '.join(
                '{id: f%d, ripe: true, position: [0, 0.25, 0.3], stem_root: [0, 0.25, 0.4]}' % i
                for i in range(60)
            )
            + '\n',
            '60 fruits, more than the 50 allowed',
        ),
        (
            'table_top_z: 0.4\nfruits:\n  - {id: a, ripe: true, position: [0, 0.25, 0.3], '
            'stem_root: [0, 0.25, '
            '0.4], stiffness: stiff}\n',
            'stiffness must be a number',
        ),
    ],
)
def test_hostile_scene_files_are_refused_quickly_in_one_line(tmp_path, text, words):
    import time
    path = tmp_path / 'hostile.yaml'
    path.write_text(text)
    began = time.monotonic()
    with pytest.raises(SceneError) as info:
        Scene.from_yaml(path, max_fruits=50)
    assert time.monotonic() - began < 1.0
    assert words in str(info.value) and '\n' not in str(info.value), str(info.value)


def test_scene_files_that_are_not_small_regular_utf8_files_are_refused(tmp_path):
    import os
    fifo = tmp_path / 'fifo.yaml'
    os.mkfifo(fifo)                         # opening it would wait for a writer forever
    with pytest.raises(SceneError, match='not a regular file'):
        Scene.from_yaml(fifo)
    with pytest.raises(SceneError, match='a directory'):
        Scene.from_yaml(tmp_path)
    big = tmp_path / 'big.yaml'
    big.write_text('# ' + 'x' * (1 << 20) + '\n')
    with pytest.raises(SceneError, match='larger than'):
        Scene.from_yaml(big)
    binary = tmp_path / 'binary.yaml'
    binary.write_bytes(b'\xff\xfe\x00table_top_z')
    with pytest.raises(SceneError, match='not UTF-8'):
        Scene.from_yaml(binary)


def test_aliases_within_the_bounds_still_work(tmp_path):
    path = tmp_path / 'aliases.yaml'
    path.write_text('table_top_z: 0.4\nroot: &root [0.0, 0.25, 0.4]\nfruits:\n'
                    '  - {id: a, ripe: true, position: [0.0, 0.25, 0.3], stem_root: *root}\n'
                    '  - {id: b, ripe: false, position: [0.0, 0.25, 0.28], stem_root: *root}\n')
    assert Scene.from_yaml(path).ids == ('a', 'b')


@pytest.mark.parametrize('bad', ['\n[ERROR] fake log line', '\x00', '\x1b[2J', '\u202e', '\u2066',
                                 '\x85', '\r'])
def test_an_id_that_could_forge_or_reorder_a_line_is_refused_and_named_escaped(bad, tmp_path):
    """A fruit id with a newline, NUL or bidi override was printed raw by iprompt-plan."""
    from iprompt_ros.errors import UNPRINTABLE, printable

    fruit_id = f't{bad}x'
    for make in (lambda: Scene.from_dict(scene_dict(good_entry(id=fruit_id)), name='s'),
                 lambda: Scene(ids=(fruit_id,), ripe=[True], positions=[[0.0, 0.25, 0.3]],
                               stem_roots=[[0.0, 0.25, 0.4]], table_top_z=0.4)):
        with pytest.raises(SceneError) as refused:
            make()
        message = str(refused.value)
        assert f"fruit id '{printable(fruit_id)}' holds" in message, message
        assert not UNPRINTABLE.intersection(message), message
    # the id is checked before a message below names it (here: a missing field)
    entry = good_entry(id=fruit_id)
    del entry['position']
    with pytest.raises(SceneError, match='holds') as refused:
        Scene.from_dict(scene_dict(entry))
    assert not UNPRINTABLE.intersection(str(refused.value))


@pytest.mark.parametrize('field', ['frame_id', 'kind'])
def test_a_frame_or_kind_with_a_control_character_is_refused(field):
    data = {**scene_dict(good_entry()), field: 'arm\nbase'}
    with pytest.raises(SceneError, match=rf"{field} 'arm\\nbase' holds \\n \(U\+000A\)"):
        Scene.from_dict(data)


def test_a_scene_file_named_with_a_newline_is_refused_in_one_line(tmp_path):
    import yaml

    path = tmp_path / 'evil\n[ERROR] fake.yaml'
    path.write_text(yaml.safe_dump(scene_dict(good_entry())))
    with pytest.raises(SceneError) as refused:
        Scene.from_yaml(path)
    assert '\n' not in str(refused.value) and "scene name 'evil\\n[ERROR] fake'" in str(
        refused.value)


@given(st.text(alphabet=st.characters(blacklist_categories=('Cc', 'Cs')), min_size=1,
               max_size=12).filter(lambda t: t.isprintable()))
@settings(max_examples=50)
def test_printable_ids_of_any_script_are_kept(fruit_id):
    scene = Scene.from_dict(scene_dict(good_entry(id=fruit_id)))
    assert scene.ids == (fruit_id,)
