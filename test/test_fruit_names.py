"""The allocator's fruit names across frames of detectors that disagree (R10), without ROS."""

from __future__ import annotations

import numpy as np
import pytest

from iprompt_ros.behaviour.fruit_names import FruitNames

ROW = np.array([[-0.35, 0.26, 0.3], [-0.2, 0.26, 0.3], [-0.17, 0.28, 0.31], [0.2, 0.26, 0.3]])
OFF = np.array([0.06, 0.0, 0.0])


def test_a_second_detector_is_learned_as_an_offset_and_its_single_fruit_frames_keep_the_name():
    names = FruitNames(0.05)
    assert names.name(ROW).names == ['ripe_0', 'ripe_1', 'ripe_2', 'ripe_3']
    naming = names.name(ROW + OFF)
    # ripe_1 + 6 cm is 3 cm from ripe_2: a gate alone would take it for ripe_2
    assert naming.names == ['ripe_0', 'ripe_1', 'ripe_2', 'ripe_3'] and naming.learned
    assert naming.offset == pytest.approx(OFF) and not naming.reference
    assert 'disagree' in naming.warning(0.05) and '6.0 cm' in naming.warning(0.05)
    assert not names.name(ROW + OFF).learned and names.name(ROW).warning(0.05) == ''
    assert names.name(ROW).reference and not names.name(ROW + OFF).reference
    # the row picked down to one fruit: no consensus in a frame, the offset learned names it
    assert names.name(ROW[3:]).names == ['ripe_3']
    assert names.name(ROW[3:] + OFF).names == ['ripe_3']
    assert names.name(ROW[3:]).names == ['ripe_3']


def test_another_scene_is_not_taken_for_a_disagreeing_detector():
    names = FruitNames(0.05)
    names.name(ROW)
    rng = np.random.default_rng(3)
    other = np.column_stack([rng.uniform(-0.45, 0.45, 8), rng.uniform(0.2, 0.35, 8),
                             rng.uniform(0.25, 0.35, 8)])
    naming = names.name(other)
    assert not naming.learned
    assert len(naming.new) >= 6          # only fruits within the gate of an old one keep a name


def test_names_are_forgotten_after_frames_unseen_and_never_given_again():
    names = FruitNames(0.05, forget_after=3)
    names.name(ROW[:1])
    for _ in range(4):
        names.name(ROW[3:])
    assert 'ripe_0' not in names.positions
    assert names.name(ROW[:1]).names == ['ripe_2']
